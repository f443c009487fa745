"""The lab bench scene, assembled with ``mujoco.MjSpec`` and compiled once per scenario.

World frame: origin at the centre of the table top, x to the right, y away from the operator,
z up (metres). A Franka Panda stands at the back edge of the bench (``sim.robot``); labware,
stations and tools are defined in ``sim.labware``. The hand holds what it grasps by the friction
of its finger pads (``sim.grasp``); the solver settings that make that hold are ``SceneCfg.grip``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from sim import labware as lw
from sim.grasp import GripCfg
from sim.labware import BALANCE_TOP_Z, StationCfg, ToolCfg, VesselCfg
from sim.profile import STOCK_LABELS
from sim.robot import GRIPPER_BODY, TCP_SITE, ArmCfg, attach_arm

__all__ = ["SceneCfg", "build_spec", "compile_scene", "GRIPPER_BODY", "TCP_SITE", "BALANCE_TOP_Z"]

CAMERA = "rgbd_camera"
BALANCE_SENSOR = "balance_force"
PAN_BODY = "balance_pan"
PAN_RADIUS_M = 0.06

# Camera: RealSense D435 colour stream at 640x480 (fx = fy ~ 615 px) -> vertical FOV ~ 42.6 deg.
CAMERA_WIDTH = 640
CAMERA_HEIGHT = 480
CAMERA_FOCAL_PX = 615.0
CAMERA_FOVY_DEG = float(np.degrees(2 * np.arctan(CAMERA_HEIGHT / 2 / CAMERA_FOCAL_PX)))


def default_stations() -> list[StationCfg]:
    """The pH / EC bench: water, HCl, NaOH and KCl."""
    return [
        StationCfg(name="station_water", reagent="water", label_molar=None, pos=(-0.32, 0.22), rgba=(0.35, 0.55, 0.95, 1)),
        StationCfg(name="station_acid", reagent="HCl", label_molar=STOCK_LABELS["HCl"], pos=(-0.20, 0.22), rgba=(0.90, 0.20, 0.15, 1)),
        StationCfg(name="station_base", reagent="NaOH", label_molar=STOCK_LABELS["NaOH"], pos=(-0.08, 0.22), rgba=(0.60, 0.20, 0.80, 1)),
        StationCfg(name="station_salt", reagent="KCl", label_molar=STOCK_LABELS["KCl"], pos=(0.04, 0.22), rgba=(0.95, 0.80, 0.10, 1)),
    ]


def extra_stations() -> list[StationCfg]:
    """More of the shelf: acetic acid, the two phosphates and NaCl, right of the pH bench."""
    return [
        StationCfg(name="station_acetic", reagent="acetic_acid", label_molar=STOCK_LABELS["acetic_acid"], pos=(0.16, 0.22), rgba=(0.95, 0.55, 0.15, 1)),
        StationCfg(name="station_kh2po4", reagent="KH2PO4", label_molar=STOCK_LABELS["KH2PO4"], pos=(0.28, 0.22), rgba=(0.20, 0.70, 0.35, 1)),
        StationCfg(name="station_na2hpo4", reagent="Na2HPO4", label_molar=STOCK_LABELS["Na2HPO4"], pos=(0.40, 0.22), rgba=(0.15, 0.60, 0.60, 1)),
        StationCfg(name="station_nacl", reagent="NaCl", label_molar=STOCK_LABELS["NaCl"], pos=(-0.44, 0.22), rgba=(0.85, 0.85, 0.85, 1)),
    ]


def tubes_for(stations: list[StationCfg]) -> list[VesselCfg]:
    """One 15 mL tube per station in the rack in front of it, tinted like its reagent."""
    return [lw.test_tube_15ml(st.tube, (st.pos[0], 0.12), (st.rgba[0], st.rgba[1], st.rgba[2], 1.0)) for st in stations]


def default_tools() -> list[ToolCfg]:
    return [
        ToolCfg(name="probe", pos=(0.22, 0.02), radius_m=0.006, height_m=0.16, mass_g=40.0, rgba=(0.10, 0.10, 0.12, 1)),
        ToolCfg(name="rod", pos=(0.22, -0.12), radius_m=0.006, height_m=0.18, mass_g=12.0, rgba=(0.85, 0.85, 0.80, 1)),
    ]


@dataclass(kw_only=True)
class SceneCfg:
    """What is on the bench. Defaults: the pH / EC bench of the paper's platform.

    Attributes:
        beakers: Vessels that are not tubes. The one at ``balance_pos`` stands on the pan.
        stations: Reagent stations; ``tubes`` default to one per station.
        tools: Probe and stirring rod in their holders.
        arm: Where the Panda stands.
        grip: How the hand holds (friction pads; the weld only as ``bench grasp``'s reference)
            and the solver settings for it.
    """

    # 4 ms: the Panda's servos and the pads' grip are stable with implicitfast at this step,
    # and it halves the physics cost of every motion (see docs/simulator.md, benchmarks).
    timestep_s: float = 0.004
    beakers: list[VesselCfg] = field(default_factory=lambda: [lw.beaker_250ml("beaker", (0.0, 0.0))])
    stations: list[StationCfg] = field(default_factory=default_stations)
    tubes: list[VesselCfg] | None = None
    tools: list[ToolCfg] = field(default_factory=default_tools)
    rinse_cup_pos: tuple[float, float] = (0.32, 0.02)
    balance_pos: tuple[float, float] = (0.0, 0.0)
    camera_pos: tuple[float, float, float] = (0.0, -0.75, 0.62)
    camera_target: tuple[float, float, float] = (0.0, 0.06, 0.02)
    arm: ArmCfg = field(default_factory=ArmCfg)
    grip: GripCfg = field(default_factory=GripCfg)
    # Shadows cost ~25 ms a frame in software GL (llvmpipe on 2 cores), more than the rest of
    # the RGB pass; off by default to keep a 640x480 RGB-D frame under 40 ms.
    shadows: bool = False
    shadow_size: int = 1024
    # Let labware at rest sleep (MuJoCo skips its dynamics and its resting contacts, 3/4 of
    # the step). Whatever stands on the balance pan is kept awake: the load cell must feel it.
    sleep: bool = True

    def __post_init__(self) -> None:
        if self.tubes is None:
            self.tubes = tubes_for(self.stations)

    @classmethod
    def full_shelf(cls, **kwargs) -> "SceneCfg":
        """The bench with all eight reagents: water, HCl, NaOH, KCl, acetic acid, KH2PO4,
        Na2HPO4 and NaCl."""
        return cls(stations=[*default_stations(), *extra_stations()], **kwargs)

    @property
    def vessels(self) -> list[VesselCfg]:
        return [*self.beakers, *(self.tubes or [])]

    def graspables(self) -> list[str]:
        return [*(v.name for v in self.vessels if v.graspable), *(t.name for t in self.tools)]


def _look_at_xyaxes(pos: np.ndarray, target: np.ndarray) -> list[float]:
    """MuJoCo camera ``xyaxes`` for a camera at ``pos`` looking at ``target`` (z up)."""
    forward = target - pos
    forward /= np.linalg.norm(forward)
    x_axis = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(x_axis, forward)
    return [*x_axis.tolist(), *y_axis.tolist()]


def build_spec(cfg: SceneCfg | None = None) -> mujoco.MjSpec:
    """Author the bench as an ``MjSpec`` (not yet compiled)."""
    cfg = cfg or SceneCfg()
    spec = mujoco.MjSpec()
    spec.modelname = "labevolver_bench"
    spec.compiler.degree = False  # joint ranges in radians, like every other angle in our code
    spec.option.timestep = cfg.timestep_s
    if cfg.sleep:
        spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    spec.visual.global_.offwidth = CAMERA_WIDTH
    spec.visual.global_.offheight = CAMERA_HEIGHT
    spec.visual.quality.shadowsize = cfg.shadow_size
    # No multisampling: 4x MSAA nearly doubles the software rasteriser's time for edges that a
    # 640x480 depth camera does not resolve anyway.
    spec.visual.quality.offsamples = 0
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]
    world = spec.worldbody

    world.add_light(name="ceiling", pos=[0, 0, 1.8], dir=[0, 0, -1], diffuse=[0.75, 0.75, 0.75], castshadow=cfg.shadows)
    world.add_light(name="fill", pos=[0.6, -0.8, 1.2], dir=[-0.4, 0.6, -0.7], diffuse=[0.35, 0.35, 0.35], castshadow=False)
    # Lab floor, a back wall, and a bench whose top is z = 0 (deep enough for the arm's base).
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0, 0, -0.75], size=[3, 3, 0.1], rgba=[0.35, 0.36, 0.38, 1], **lw.SURFACE)
    world.add_geom(name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0.95, 0.5], size=[2.0, 0.02, 1.3], rgba=[0.80, 0.82, 0.84, 1], **lw.VISUAL)
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0.17, -0.02], size=[0.65, 0.52, 0.02], rgba=[0.92, 0.92, 0.90, 1], **lw.VISUAL)
    for i, (lx, ly) in enumerate(((-0.6, -0.3), (0.6, -0.3), (-0.6, 0.64), (0.6, 0.64))):
        world.add_geom(name=f"table_leg_{i}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[lx, ly, -0.39], size=[0.025, 0.025, 0.36], rgba=[0.45, 0.47, 0.5, 1], **lw.VISUAL)
    # The table top collides as a plane: cylinder-plane contact is analytic, cylinder-box is not
    # (a quarter of the step time with ten pieces of labware standing on it).
    world.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0, 0.17, 0], size=[0.65, 0.52, 0.01], rgba=[0.92, 0.92, 0.90, 0], group=3, **lw.SURFACE)

    _add_balance(world, cfg)
    for vessel in cfg.vessels:
        on_pan = vessel.pos == cfg.balance_pos
        lw.add_vessel(world, vessel, z0=BALANCE_TOP_Z if on_pan else 0.0)
    for st in cfg.stations:
        lw.add_station(world, st)
    for tool in cfg.tools:
        lw.add_tool(world, tool)
    # Rinse cup (deionised water) beside the probe holder; visual only.
    world.add_geom(name="rinse_cup", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[*cfg.rinse_cup_pos, 0.03], size=[0.025, 0.03, 0], rgba=[0.8, 0.9, 1.0, 0.6], **lw.VISUAL)
    lw.add_tube_rack(world, cfg.tubes or [])

    attach_arm(spec, cfg.arm)
    cfg.grip.apply(spec)

    cam_pos = np.array(cfg.camera_pos)
    world.add_camera(name=CAMERA, pos=cam_pos.tolist(), fovy=CAMERA_FOVY_DEG, mode=mujoco.mjtCamLight.mjCAMLIGHT_FIXED)
    spec.cameras[-1].alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    spec.cameras[-1].alt.xyaxes = _look_at_xyaxes(cam_pos, np.array(cfg.camera_target))

    for obj in cfg.graspables() if cfg.grip.model == "weld" else ():
        # The weld reference only. A 40 ms weld time constant: stiff enough that a full beaker
        # sags < 1 mm, soft enough to stay stable at the 4 ms step (20 ms went unstable with
        # 180 g in the hand).
        spec.add_equality(name=f"hold_{obj}", type=mujoco.mjtEq.mjEQ_WELD, name1=GRIPPER_BODY, name2=obj, objtype=mujoco.mjtObj.mjOBJ_BODY, active=False, solref=[0.04, 1.0])
    spec.add_sensor(name=BALANCE_SENSOR, type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="load_cell")
    return spec


def _add_balance(world: mujoco.MjsBody, cfg: SceneCfg) -> None:
    x, y = cfg.balance_pos
    base = world.add_body(name="balance", pos=[x, y, 0])
    base.add_geom(name="balance_housing", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, -0.02, 0.02], size=[0.08, 0.11, 0.02], rgba=[0.2, 0.22, 0.25, 1], **lw.STATION)
    base.add_geom(name="balance_display", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, -0.125, 0.025], size=[0.05, 0.006, 0.012], rgba=[0.1, 0.5, 0.3, 1], **lw.VISUAL)
    # The pan is a child without a joint: the force sensor at its site reads the constraint
    # force that holds the pan and whatever rests on it, which is what a load cell measures.
    pan = base.add_body(name=PAN_BODY, pos=[0, 0, BALANCE_TOP_Z - 0.003])
    # 20 mm deep (its top where a pan's is, the rest inside the housing): a 300 g beaker that
    # slips from the hand in a pour hits it at ~2 m/s, and went through a 6 mm one into the table.
    pan.add_geom(name="balance_pan_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0, 0, -0.007], size=[PAN_RADIUS_M, 0.010, 0], mass=0.15, rgba=[0.75, 0.76, 0.78, 1], **lw.SURFACE)
    pan.add_site(name="load_cell", pos=[0, 0, 0], group=4)


def compile_scene(cfg: SceneCfg | None = None) -> tuple[mujoco.MjModel, mujoco.MjSpec]:
    """Compile the bench; returns the model and the spec it came from (for the MJCF)."""
    spec = build_spec(cfg)
    model = spec.compile()
    return model, spec
