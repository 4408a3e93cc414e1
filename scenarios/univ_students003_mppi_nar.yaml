# UNIV (UCY students003), the densest ETH/UCY scene and the paper's test scene, with MPPI-NAR
# (the learned NAR people model, planner/weights/nar.pt) and tangible people.
# Needs the ETH/UCY data directory (--data-dir or TWIN_DATA); 0.4 s per 10-frame step.
# What you will see (seed 0): the goal at 19.7 s (success true), closest person centre 0.46 m,
# no contact, path 12.0 m.
version: 1
name: univ_students003_mppi_nar
description: LoCoBot crosses the UNIV plaza through the students003 crowd, planned by MPPI-NAR (learned people model, planner/weights/nar.pt)
seed: 0
timeout_s: 40.0
robot:
  start: {x: 2.0, y: 7.0, yaw_rad: 0.0}
goal: {x: 13.0, y: 7.0}
people:
  dataset: univ/test/students003.txt
  seconds_per_step: 0.4
  start_s: 100.0
# The learned model's imitation reward (phi3) pulls plans toward how people pass each other, closer
# than tangible bodies allow (robot 0.178 m + person 0.2 m touch at a centre distance of 0.378 m):
# the collision reward's threshold is moved from the paper's 0.2 m (point metrics) to 0.4 m.
planner:
  name: mppi-nar
  params:
    critics:
      collision: {gamma_m: 0.4}
