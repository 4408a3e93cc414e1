"""The LoCoBot crowd-navigation digital twin: everything that touches MuJoCo."""

import os

# dm_control chooses its OpenGL backend when it is first imported and tries GLFW, which warns on
# every run on a machine without a display. Headless is this tool's normal case, so EGL is the
# default there; an explicit MUJOCO_GL always wins (the renderer probes and reports backends).
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

# numpy's OpenBLAS starts a thread per core, and on the twin's small arrays (DWA's windows, the lidar,
# the replay) a second thread only spins: a 10 s UNIV DWA run used twice the CPU time for a slower
# wall clock (issue 14). One thread unless the user says otherwise; it takes effect only if numpy
# is not imported yet, as in every `twin` command (bench workers set it too, `twin.bench.runner`).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
