# UNIV (UCY students003), the densest ETH/UCY scene and the paper's test scene, with MPPI
# (constant-velocity predictions) and tangible people.
# Needs the ETH/UCY data directory (--data-dir or TWIN_DATA); 0.4 s per 10-frame step.
# What you will see (seed 0): the goal at 20.4 s, but one person brushes the robot (person_contact
# true, success false; closest centre 0.27 m, no centre-distance collision, success_paper true).
version: 1
name: univ_students003_mppi
description: LoCoBot crosses the UNIV plaza through the students003 crowd, planned by MPPI (constant velocity)
seed: 0
timeout_s: 40.0
robot:
  start: {x: 2.0, y: 7.0, yaw_rad: 0.0}
goal: {x: 13.0, y: 7.0}
people:
  dataset: univ/test/students003.txt
  seconds_per_step: 0.4
  start_s: 100.0
planner:
  name: mppi
