"""Camera frames of the default bench at rest, rendered from sim's own MJCF scene.

A bench without robot physics (``sim.benches.chemistry``) still owes the agent real RGB-D
frames: the agent locates labware from the camera, never from a list. This module compiles
the MuJoCo bench of ``sim.scene`` once, parks the arm as ``sim.Lab`` does after a reset, and
renders what the bench camera sees: every labware item where the scene puts it, with the held
object out of view and the sample beaker's liquid column at the sample's fill level. Nothing is
stepped; the scene does not move on such a bench, so a frame is a function of what is held and
how full the beaker is, and is rendered once per such state in a process.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import mujoco

from sim import scene as sc
from sim.camera import RGBDFrame, capture, offscreen_renderer
from sim.physics import BenchPhysics

#: Fill levels are rendered to this resolution, m (finer changes are below a pixel or two).
FILL_STEP_M = 0.002


@dataclass(frozen=True)
class Placement:
    """Where one labware item stands at rest: body centre and grasp point, m (world frame)."""

    centre: tuple[float, float, float]
    grasp: tuple[float, float, float]


class _Scene:
    """The compiled default bench, its renderer and its at-rest pose."""

    def __init__(self) -> None:
        self.cfg = sc.SceneCfg()
        model, _ = sc.compile_scene(self.cfg)
        self.physics = BenchPhysics()
        self.physics.bind(model, self.cfg, control_dt_s=0.02)
        self.physics.start_pose(self.cfg.arm.home_q)
        self.model, self.data = self.physics.model, self.physics.data
        self._renderer: mujoco.Renderer | None = None
        self.rest_qpos = self.data.qpos.copy()

    def placements(self) -> dict[str, Placement]:
        out = {}
        for name in [*(v.name for v in self.cfg.vessels), *(t.name for t in self.cfg.tools)]:
            out[name] = Placement(tuple(self.physics.body_pos(name).round(5).tolist()),
                                  tuple(self.physics.site_pos(f"{name}_grasp").round(5).tolist()))
        return out

    def render(self, hidden: str | None, fill_m: float) -> RGBDFrame:
        m, d = self.model, self.data
        d.qpos[:] = self.rest_qpos
        if hidden is not None:
            # Out of the camera's view (below the floor): the hand holds it above the bench.
            adr = m.jnt_qposadr[m.joint(f"{hidden}_free").id]
            d.qpos[adr + 2] = -5.0
        gid = m.geom("beaker_liquid").id
        height = next(v.height_m for v in self.cfg.beakers if v.name == "beaker")
        level = min(fill_m, height)
        half = max(level / 2, 0.0005)
        m.geom_size[gid, 1] = half
        m.geom_pos[gid, 2] = -height / 2 + half + 0.0005
        m.geom_rgba[gid, 3] = 0.85 if level > 0.001 else 0.0
        mujoco.mj_forward(m, d)
        if self._renderer is None:
            self._renderer = offscreen_renderer(m, sc.CAMERA_HEIGHT, sc.CAMERA_WIDTH)
        return capture(self._renderer, m, d, 0.0)


@functools.lru_cache(maxsize=1)
def _scene() -> _Scene:
    return _Scene()


def placements() -> dict[str, Placement]:
    """Where the default bench's beaker, tubes, probe and rod stand at rest."""
    return _scene().placements()


def scene_cfg() -> sc.SceneCfg:
    """The default bench's scene description (stations, labware sizes, positions)."""
    return _scene().cfg


@functools.lru_cache(maxsize=64)
def _frame(hidden: str | None, fill_steps: int) -> RGBDFrame:
    return _scene().render(hidden, fill_steps * FILL_STEP_M)


def frame(hidden: str | None, liquid_ml: float, t_lab: float) -> RGBDFrame:
    """The bench camera's RGB-D frame with ``hidden`` held (None: empty hand) and the sample
    beaker holding ``liquid_ml``, stamped ``t_lab``. The arrays are the caller's to keep."""
    radius = next(v.radius_m for v in scene_cfg().beakers if v.name == "beaker")
    fill_m = liquid_ml * 1e-6 / (math.pi * radius**2)
    f = _frame(hidden, int(round(fill_m / FILL_STEP_M)))
    return replace(f, rgb=f.rgb.copy(), depth_m=f.depth_m.copy(), camera_to_base=f.camera_to_base.copy(), t_lab=t_lab)
