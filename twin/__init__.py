"""The LoCoBot crowd-navigation digital twin: everything that touches MuJoCo."""

import os

# dm_control chooses its OpenGL backend when it is first imported and tries GLFW, which warns on
# every run on a machine without a display. Headless is this tool's normal case, so EGL is the
# default there; an explicit MUJOCO_GL always wins (the renderer probes and reports backends).
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
