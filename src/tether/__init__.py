"""tether: few-demo trajectory warping and autonomous functional play for robot arms."""

import os as _os

# Headless rendering: MuJoCo reads MUJOCO_GL when it is first imported, so set it before any
# tether module imports mujoco. A user's own setting (e.g. osmesa, glfw) wins.
if not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
