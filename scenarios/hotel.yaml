# HOTEL (BIWI seq_hotel) with its tram stop (`scene: hotel`: the shelter and three poles along the
# sidewalk's edge, rebuilt from the data's originals/, twin/scenes.py): the robot drives along the
# sidewalk past them, among the people walking both ways. Needs the ETH/UCY data directory.
# What you will see (seed 0): the goal at 20.1 s, but a person walking by touches the robot (person_contact
# true, success false; closest centre 0.27 m).
version: 1
name: hotel
description: LoCoBot drives along the HOTEL sidewalk past the tram stop's shelter and poles
seed: 0
timeout_s: 40.0
robot:
  start: {x: 0.3, y: -8.5, yaw_rad: 1.5707963267948966}
goal: {x: 0.3, y: 3.0}
people:
  dataset: hotel/test/biwi_hotel.txt
  start_s: 372.0
scene: hotel
planner:
  name: mppi
