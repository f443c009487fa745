"""The only door between the agent and a lab: ``LabInterface``.

A simulated lab (``sim.Lab``) and a real robot backend both satisfy it structurally. It gives
what a real lab gives: camera frames with their calibration, instrument readings, the result of
an atomic action, and a clock. No poses of objects, no true concentrations.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


class RGBDFrame(Protocol):
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32, metres along the optical axis
    fx: float
    fy: float
    cx: float
    cy: float
    # Camera pose in the robot base frame (calibration): 4x4, camera looks along -z, y up
    # (the OpenGL / MuJoCo convention).
    camera_to_base: np.ndarray
    t_lab: float


class SensorReadings(Protocol):
    balance_g: float | None
    balance_stable: bool
    ph: float | None
    ec_us_cm: float | None
    t_lab: float


class ActionResult(Protocol):
    ok: bool
    fault: str | None  # machine-readable code, e.g. "grasp.missed"
    message: str
    feedback: dict[str, Any]  # what actuators and instruments reported
    lab_time_s: float


@runtime_checkable
class LabInterface(Protocol):
    def reset(self, seed: int | None = None, scenario: str = "ph", liquid: str | None = None) -> None:
        """The bench in its starting state for ``scenario`` (ph, phec, pour); a pour's ``liquid``
        is one of ``agents.goals.POUR_LIQUIDS`` (None: the lab's own)."""
        ...

    def capture_rgbd(self) -> RGBDFrame: ...

    def read_sensors(self) -> SensorReadings: ...

    def execute(self, action: dict[str, Any]) -> ActionResult: ...

    def clock(self) -> float: ...

    def scene_objects(self) -> list[str]: ...

    def inventory(self) -> list[dict[str, Any]]:
        """What the lab's inventory sheet says: id, kind, capacity, reagent and label."""
        ...

    def robot_limits(self) -> dict[str, Any]: ...
