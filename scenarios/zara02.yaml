# ZARA (UCY crowds_zara02) with its shop front (`scene: zara2`, rebuilt from the data's originals/,
# twin/scenes.py): the robot drives along the sidewalk beside the shops, where people stop at the
# windows and walk both ways. Needs the ETH/UCY data directory (--data-dir or TWIN_DATA).
# What you will see (seed 0): the goal at 28.2 s, but a person on the crowded sidewalk touches the robot
# (person_contact true, success false; closest centre 0.34 m).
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
