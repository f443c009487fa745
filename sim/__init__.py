"""The simulated lab: MuJoCo bench, PHREEQC chemistry, instruments and the hidden lab profile.

Imports nothing else of ours; ``agents`` reaches it only through ``LabInterface``.
"""

import os

# Headless rendering: MuJoCo picks its OpenGL platform when it is first imported, so this must
# come before anything imports mujoco. EGL works without a display (Mesa or NVIDIA).
os.environ.setdefault("MUJOCO_GL", "egl")

from sim.faults import FaultConfig  # noqa: E402
from sim.lab import Lab, LabCfg  # noqa: E402
from sim.scene import SceneCfg  # noqa: E402

__all__ = ["Lab", "LabCfg", "SceneCfg", "FaultConfig"]
