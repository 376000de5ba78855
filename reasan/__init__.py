"""reasan: REASAN on MuJoCo - modular reactive safe navigation for the Unitree Go2."""

import os

# Offscreen rendering must pick its GL platform before mujoco is imported; EGL works headless.
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
