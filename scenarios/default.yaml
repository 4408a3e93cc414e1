# The default scenario: runs on a fresh machine without any dataset.
# Two synthetic flows of people (scenarios/crowds/crossing.txt, made by `python -m twin.synthetic`)
# cross the robot's straight path; a few static obstacles stand beside it.
# What you will see (seed 0): DWA weaves through both flows and reaches the goal at 21.5 s, but
# a walking person's swinging leg touches it (person_contact true, success false, success_paper
# true), closest person centre 0.38 m: DWA plans against people as they stand, and their feet reach
# 0.35 m ahead of them. With capsule people (people.body: capsule) it succeeds, closest 0.39 m;
# default_mppi.yaml keeps clear of the legs.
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
obstacles:
  - {type: cylinder, center: [1.5, -0.9], radius_m: 0.25, height_m: 1.0}
  - {type: wall, points: [[-1.0, 2.0], [2.5, 2.0], [2.5, 3.0]], thickness_m: 0.1, height_m: 1.0}
  - {type: box, center: [9.2, 1.0], size: [0.6, 0.6], yaw_rad: 0.3, height_m: 0.8}
planner:
  name: dwa
