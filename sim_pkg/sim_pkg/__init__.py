"""MuJoCo simulation of a dVRK PSM under a dVRK ECM camera, with scenarios and the sim node."""
import os

# A node executable gets its start-up SIGINT handler before the imports below
# (common_pkg.startup_signals; a no-op in tools and tests).
from common_pkg import startup_signals  # noqa: F401

# MuJoCo picks its GL back-end when it is first imported: default to headless EGL (a full ROS
# install has no venv .pth setting it), unless the user chose one.
os.environ.setdefault('MUJOCO_GL', 'egl')
