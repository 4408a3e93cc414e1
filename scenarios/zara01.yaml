# ZARA (UCY crowds_zara01): people walk along a shop front; the robot, with DWA, walks against the
# flow. Needs the ETH/UCY data directory (--data-dir or TWIN_DATA).
# What you will see (seed 0): the goal at 24.9 s, but people walking into the robot touch it
# (person_contact and collision_021 true, success false; closest centre 0.20 m): DWA, which scores
# people as they stand, gives way too late to oncoming people.
version: 1
name: zara01
description: LoCoBot walks against the flow along the ZARA sidewalk
seed: 0
timeout_s: 40.0
robot:
  start: {x: 13.0, y: 5.0, yaw_rad: 3.141592653589793}
goal: {x: 2.0, y: 5.0}
people:
  dataset: zara1/test/crowds_zara01.txt
  seconds_per_step: 0.4
  start_s: 40.0
planner:
  name: dwa
