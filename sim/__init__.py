"""The simulated worlds: the MuJoCo bench (PHREEQC chemistry, instruments, the hidden lab profile),
the chemistry-only bench, and the ALFWorld text world (``sim.alfworld``).

Imports nothing else of ours; ``agents`` reaches it only through ``LabInterface`` and the
text-world protocol. The bench's names (``Lab``, ``LabCfg``, ...) load on first use, so a text
game (``import sim.alfworld``) never loads MuJoCo.
"""

from __future__ import annotations

import importlib
import os
from typing import TYPE_CHECKING, Any

# Headless rendering: MuJoCo picks its OpenGL platform when it is first imported, so this must
# come before anything imports mujoco. EGL works without a display (Mesa or NVIDIA).
os.environ.setdefault("MUJOCO_GL", "egl")

if TYPE_CHECKING:
    from sim.faults import FaultConfig
    from sim.lab import Lab, LabCfg
    from sim.scene import SceneCfg

#: Exported name -> the module that defines it.
_EXPORTS = {"Lab": "sim.lab", "LabCfg": "sim.lab", "SceneCfg": "sim.scene", "FaultConfig": "sim.faults"}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups find it without coming here
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})


__all__ = ["Lab", "LabCfg", "SceneCfg", "FaultConfig"]
