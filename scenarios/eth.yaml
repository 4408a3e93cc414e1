# ETH (BIWI seq_eth) with its walls (`scene: eth`, rebuilt from the data's originals/, twin/scenes.py):
# the robot drives up the corridor between the side walls to the doorway in the end wall that the
# recorded people come through, against their flow. Needs the ETH/UCY data directory (--data-dir or TWIN_DATA).
# What you will see (seed 0): the goal at 19.7 s, no contact, closest centre 0.38 m.
version: 1
name: eth
description: LoCoBot drives up the ETH corridor to its doorway, among the people who come through it
seed: 0
timeout_s: 40.0
robot:
  start: {x: 1.0, y: 6.0, yaw_rad: 0.0}
goal: {x: 12.8, y: 5.6}
people:
  dataset: eth/test/biwi_eth.txt
  start_s: 0.0
scene: eth
planner:
  name: mppi
