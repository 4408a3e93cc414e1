# The default scene planned by MPPI with constant-velocity predictions; no dataset needed.
# Two synthetic flows of people (scenarios/crowds/crossing.txt, made by `python -m twin.synthetic`)
# cross the robot's straight path; a few static obstacles stand beside it.
# What you will see (seed 0, people with legs, the default body): MPPI reaches the goal at 16.4 s
# (success true), closest person centre 0.57 m, no contact, path 9.7 m: faster and wider of people
# than DWA (default.yaml).
version: 1
name: default_mppi
description: LoCoBot crosses two flows of walking people to a goal 10 m ahead, planned by MPPI (constant velocity)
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
  name: mppi
