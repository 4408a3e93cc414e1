# MPPI (constant-velocity predictions, paper defaults: 800 samples x 12 steps of 0.4 s) through the
# synthetic crossing flows. The planner runs torch on one intra-op thread (its `threads` default),
# so the exact lane holds whatever torch's process-wide thread count is.
version: 1
name: mppi_crossing
timeout_s: 20.0
goal: {x: 10.0, y: 0.0}
people: {file: ../crowds/crossing.txt, body: capsule}
planner: {name: mppi}
