# The default scenario: runs on a fresh machine without any dataset.
# Two synthetic flows of people (scenarios/crowds/crossing.txt, made by `python -m twin.synthetic`)
# cross the robot's straight path; a few static obstacles stand beside it.
# What you will see (seed 0): DWA weaves through both flows and reaches the goal at 20.9 s
# (termination goal, success true), closest person centre 0.39 m, no contact, path 11.3 m.
# The people are capsules here (people.body: capsule): DWA plans against people as they stand, and
# walking people with legs (the default body) kick it over in 4 of seeds 0-5; default_mppi.yaml
# shows this scene with legged people.
version: 1
name: default
description: LoCoBot crosses two flows of walking people to a goal 10 m ahead
seed: 0
timeout_s: 40.0
robot:
  start: {x: 0.0, y: 0.0, yaw_rad: 0.0}
goal: {x: 10.0, y: 0.0, tolerance_m: 0.3}
people:
  file: crowds/crossing.txt
  seconds_per_step: 0.4
  body: capsule
obstacles:
  - {type: cylinder, center: [1.5, -0.9], radius_m: 0.25, height_m: 1.0}
  - {type: wall, points: [[-1.0, 2.0], [2.5, 2.0], [2.5, 3.0]], thickness_m: 0.1, height_m: 1.0}
  - {type: box, center: [9.2, 1.0], size: [0.6, 0.6], yaw_rad: 0.3, height_m: 0.8}
planner:
  name: dwa
