# ZARA (UCY crowds_zara02) with its shop front (`scene: zara2`, rebuilt from the data's originals/,
# twin/scenes.py): the robot drives along the sidewalk beside the shops, where people stop at the
# windows and walk both ways. Needs the ETH/UCY data directory (--data-dir or TWIN_DATA).
# What you will see (seed 0): people on the crowded sidewalk walk into the robot and knock it over at
# 17.5 s (termination tipped_over; closest centre 0.10 m): MPPI with constant-velocity people does not
# keep clear of legs that swing 0.35 m ahead of their owners (with capsule people, body: capsule, it
# reached the goal at 38.2 s with one touch).
version: 1
name: zara02
description: LoCoBot drives along the ZARA shop front among the people on the sidewalk
seed: 0
timeout_s: 40.0
robot:
  start: {x: 1.5, y: 6.5, yaw_rad: 0.0}
goal: {x: 14.0, y: 6.5}
people:
  dataset: zara2/test/crowds_zara02.txt
  seconds_per_step: 0.4
  start_s: 180.0
scene: zara2
planner:
  name: mppi
