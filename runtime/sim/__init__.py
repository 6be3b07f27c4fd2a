"""The simulated HSR world in MuJoCo: scenes, head-camera vision, placo reachability, skills."""

import os

# MuJoCo picks its OpenGL backend when it is first imported: render headless unless told otherwise.
os.environ.setdefault("MUJOCO_GL", "egl")
