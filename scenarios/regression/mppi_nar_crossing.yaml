# MPPI-NAR (the paper's preset: NAR best responses of the people to each of 800 plans) through the
# synthetic crossing flows: holds the compiled NAR rollout (planner/models/nar_kernel.py, numba) to
# its golden, so a change of the kernel, of numba/LLVM or of the weights shows up here. The route is
# in the fingerprint (numba's version).
version: 1
name: mppi_nar_crossing
timeout_s: 20.0
goal: {x: 10.0, y: 0.0}
people: {file: ../crowds/crossing.txt, body: capsule}
planner: {name: mppi-nar}
