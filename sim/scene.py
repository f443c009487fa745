"""The lab bench scene, assembled with ``mujoco.MjSpec`` and compiled once.

World frame = robot base frame: origin at the centre of the table top, x to the right, y away
from the operator, z up (metres). Everything the agent may touch is a free body so that the
balance feels it through contact; the arm carries objects through weld constraints that the
grasp action switches on (the fingers are visual: contact-rich grasping is not what this lab
is about, and it would cost us the real-time factor).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

# Collision groups: labware collides with the table and the balance pan, never with other
# labware (a tube carried past a bottle should not snag: the gate checks reach instead).
_SURFACE = dict(contype=2, conaffinity=2)
_LABWARE = dict(contype=4, conaffinity=2)
_VISUAL = dict(contype=0, conaffinity=0)

GRIPPER_BODY = "gripper"
TCP_SITE = "tcp"
CAMERA = "rgbd_camera"
BALANCE_SENSOR = "balance_force"
PAN_BODY = "balance_pan"

# Camera: RealSense D435 colour stream at 640x480 (fx = fy ~ 615 px) -> vertical FOV ~ 42.6 deg.
CAMERA_WIDTH = 640
CAMERA_HEIGHT = 480
CAMERA_FOVY_DEG = float(np.degrees(2 * np.arctan(CAMERA_HEIGHT / 2 / 615.0)))


@dataclass(kw_only=True)
class VesselCfg:
    """A container: an open cylinder (beaker or test tube) with a liquid inside."""

    name: str
    pos: tuple[float, float]
    radius_m: float
    height_m: float
    glass_mass_g: float
    capacity_ml: float
    rgba: tuple[float, float, float, float]
    graspable: bool = True


@dataclass(kw_only=True)
class ToolCfg:
    """A tool the arm picks up: the water-quality probe or the stirring rod."""

    name: str
    pos: tuple[float, float]
    radius_m: float
    height_m: float
    mass_g: float
    rgba: tuple[float, float, float, float]


@dataclass(kw_only=True)
class StationCfg:
    """A reagent bottle with a bottle-top dispenser; its nozzle dispenses into a held tube."""

    name: str
    reagent: str
    label_molar: float | None
    pos: tuple[float, float]
    rgba: tuple[float, float, float, float]


def _default_stations() -> list[StationCfg]:
    return [
        StationCfg(name="station_water", reagent="water", label_molar=None, pos=(-0.32, 0.22), rgba=(0.35, 0.55, 0.95, 1)),
        StationCfg(name="station_acid", reagent="HCl", label_molar=0.1, pos=(-0.20, 0.22), rgba=(0.90, 0.20, 0.15, 1)),
        StationCfg(name="station_base", reagent="NaOH", label_molar=0.1, pos=(-0.08, 0.22), rgba=(0.60, 0.20, 0.80, 1)),
        StationCfg(name="station_salt", reagent="KCl", label_molar=1.0, pos=(0.04, 0.22), rgba=(0.95, 0.80, 0.10, 1)),
    ]


def _default_tubes() -> list[VesselCfg]:
    # One 15 mL tube per station, standing in the rack in front of it, tinted like its reagent.
    tubes = []
    for st in _default_stations():
        x, _ = st.pos
        r, g, b, _a = st.rgba
        tubes.append(
            VesselCfg(
                name=f"tube_{st.name.removeprefix('station_')}",
                pos=(x, 0.12),
                radius_m=0.008,
                height_m=0.10,
                glass_mass_g=6.0,
                capacity_ml=15.0,
                rgba=(r, g, b, 1.0),
            )
        )
    return tubes


@dataclass(kw_only=True)
class SceneCfg:
    """What is on the bench. Defaults: the pH / EC bench of the paper's platform."""

    timestep_s: float = 0.002
    beakers: list[VesselCfg] = field(
        default_factory=lambda: [
            VesselCfg(name="beaker", pos=(0.0, 0.0), radius_m=0.0325, height_m=0.095, glass_mass_g=62.0, capacity_ml=250.0, rgba=(0.55, 0.85, 0.95, 0.55)),
        ]
    )
    tubes: list[VesselCfg] = field(default_factory=_default_tubes)
    stations: list[StationCfg] = field(default_factory=_default_stations)
    tools: list[ToolCfg] = field(
        default_factory=lambda: [
            ToolCfg(name="probe", pos=(0.22, 0.02), radius_m=0.006, height_m=0.16, mass_g=40.0, rgba=(0.10, 0.10, 0.12, 1)),
            ToolCfg(name="rod", pos=(0.22, -0.12), radius_m=0.006, height_m=0.18, mass_g=12.0, rgba=(0.85, 0.85, 0.80, 1)),
        ]
    )
    rinse_cup_pos: tuple[float, float] = (0.32, 0.02)
    balance_pos: tuple[float, float] = (0.0, 0.0)
    camera_pos: tuple[float, float, float] = (0.0, -0.75, 0.62)
    camera_target: tuple[float, float, float] = (0.0, 0.06, 0.02)
    # Gantry workspace (tcp position limits, m): the gate's reach rule reads the same numbers
    # through the lab's published robot limits.
    reach_min: tuple[float, float, float] = (-0.45, -0.30, 0.0)
    reach_max: tuple[float, float, float] = (0.45, 0.35, 0.45)


BALANCE_TOP_Z = 0.045  # pan surface height above the table, m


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
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = CAMERA_WIDTH
    spec.visual.global_.offheight = CAMERA_HEIGHT
    spec.visual.quality.shadowsize = 2048
    world = spec.worldbody

    world.add_light(name="ceiling", pos=[0, 0, 1.8], dir=[0, 0, -1], diffuse=[0.75, 0.75, 0.75], castshadow=True)
    world.add_light(name="fill", pos=[0.6, -0.8, 1.2], dir=[-0.4, 0.6, -0.7], diffuse=[0.35, 0.35, 0.35], castshadow=False)
    # Lab floor and a bench whose top is z = 0.
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0, 0, -0.75], size=[3, 3, 0.1], rgba=[0.35, 0.36, 0.38, 1], **_SURFACE)
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0.05, -0.02], size=[0.6, 0.4, 0.02], rgba=[0.92, 0.92, 0.90, 1], **_SURFACE)

    _add_balance(world, cfg)
    for vessel in [*cfg.beakers, *cfg.tubes]:
        _add_vessel(world, vessel, on_balance=vessel.pos == cfg.balance_pos)
    for st in cfg.stations:
        _add_station(world, st)
    for tool in cfg.tools:
        _add_tool(world, tool)
    # Rinse cup (deionised water) beside the probe holder; visual only.
    world.add_geom(name="rinse_cup", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[*cfg.rinse_cup_pos, 0.03], size=[0.025, 0.03, 0], rgba=[0.8, 0.9, 1.0, 0.6], **_VISUAL)
    # Tube rack: a low visual block under the tubes.
    if cfg.tubes:
        xs = [t.pos[0] for t in cfg.tubes]
        world.add_geom(name="tube_rack", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[(min(xs) + max(xs)) / 2, cfg.tubes[0].pos[1], 0.01], size=[(max(xs) - min(xs)) / 2 + 0.03, 0.02, 0.01], rgba=[0.25, 0.28, 0.32, 1], **_VISUAL)

    _add_gantry_arm(world, spec, cfg)

    cam_pos = np.array(cfg.camera_pos)
    world.add_camera(name=CAMERA, pos=cam_pos.tolist(), fovy=CAMERA_FOVY_DEG, mode=mujoco.mjtCamLight.mjCAMLIGHT_FIXED)
    spec.cameras[-1].alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    spec.cameras[-1].alt.xyaxes = _look_at_xyaxes(cam_pos, np.array(cfg.camera_target))

    for obj in [*(v.name for v in [*cfg.beakers, *cfg.tubes] if v.graspable), *(t.name for t in cfg.tools)]:
        spec.add_equality(name=f"hold_{obj}", type=mujoco.mjtEq.mjEQ_WELD, name1=GRIPPER_BODY, name2=obj, objtype=mujoco.mjtObj.mjOBJ_BODY, active=False)
    return spec


def _add_balance(world: mujoco.MjsBody, cfg: SceneCfg) -> None:
    x, y = cfg.balance_pos
    base = world.add_body(name="balance", pos=[x, y, 0])
    base.add_geom(name="balance_housing", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, -0.02, 0.02], size=[0.08, 0.11, 0.02], rgba=[0.2, 0.22, 0.25, 1], **_VISUAL)
    base.add_geom(name="balance_display", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, -0.125, 0.025], size=[0.05, 0.006, 0.012], rgba=[0.1, 0.5, 0.3, 1], **_VISUAL)
    # The pan is a child without a joint: the force sensor at its site reads the constraint
    # force that holds the pan and whatever rests on it, which is what a load cell measures.
    pan = base.add_body(name=PAN_BODY, pos=[0, 0, BALANCE_TOP_Z - 0.003])
    pan.add_geom(name="balance_pan_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.06, 0.003, 0], mass=0.15, rgba=[0.75, 0.76, 0.78, 1], **_SURFACE)
    pan.add_site(name="load_cell", pos=[0, 0, 0])
    world_spec = pan  # sensors are added to the spec by name below
    del world_spec


def _add_vessel(world: mujoco.MjsBody, v: VesselCfg, *, on_balance: bool) -> None:
    z0 = BALANCE_TOP_Z if on_balance else 0.0
    body = world.add_body(name=v.name, pos=[v.pos[0], v.pos[1], z0 + v.height_m / 2 + 0.0005])
    body.add_freejoint(name=f"{v.name}_free")
    # Collision: one solid cylinder (mass lumped, updated at run time as liquid moves).
    body.add_geom(name=f"{v.name}_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[v.radius_m, v.height_m / 2, 0], mass=v.glass_mass_g / 1000.0, rgba=list(v.rgba), **_LABWARE)
    # Visual liquid column, resized as the fill level changes (geom_size at run time).
    body.add_geom(name=f"{v.name}_liquid", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0, 0, -v.height_m / 2 + 0.001], size=[v.radius_m * 0.92, 0.0005, 0], mass=0, rgba=[0.75, 0.9, 1.0, 0.9], **_VISUAL)
    body.add_site(name=f"{v.name}_lip", pos=[0, v.radius_m, v.height_m / 2])
    body.add_site(name=f"{v.name}_grasp", pos=[0, 0, v.height_m / 2 - 0.01])


def _add_station(world: mujoco.MjsBody, st: StationCfg) -> None:
    body = world.add_body(name=st.name, pos=[st.pos[0], st.pos[1], 0])
    body.add_geom(name=f"{st.name}_bottle", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0, 0, 0.07], size=[0.035, 0.07, 0], rgba=list(st.rgba), **_VISUAL)
    body.add_geom(name=f"{st.name}_dispenser", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, -0.02, 0.16], size=[0.015, 0.03, 0.02], rgba=[0.9, 0.9, 0.9, 1], **_VISUAL)
    body.add_site(name=f"{st.name}_nozzle", pos=[0, -0.06, 0.15])


def _add_tool(world: mujoco.MjsBody, t: ToolCfg) -> None:
    body = world.add_body(name=t.name, pos=[t.pos[0], t.pos[1], t.height_m / 2 + 0.0005])
    body.add_freejoint(name=f"{t.name}_free")
    body.add_geom(name=f"{t.name}_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[t.radius_m, t.height_m / 2, 0], mass=t.mass_g / 1000.0, rgba=list(t.rgba), **_LABWARE)
    body.add_site(name=f"{t.name}_grasp", pos=[0, 0, t.height_m / 2 - 0.01])
    body.add_site(name=f"{t.name}_tip", pos=[0, 0, -t.height_m / 2])
    # The holder it stands in (visual).
    world.add_geom(name=f"{t.name}_holder", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[t.pos[0], t.pos[1], 0.015], size=[t.radius_m + 0.008, 0.015, 0], rgba=[0.3, 0.3, 0.35, 1], **_VISUAL)


def _add_gantry_arm(world: mujoco.MjsBody, spec: mujoco.MjSpec, cfg: SceneCfg) -> None:
    """A Cartesian gantry with a tilting wrist and a parallel gripper.

    Three prismatic axes place the tool centre point, a hinge about the world x axis tilts the
    wrist (that is what pours), and two prismatic fingers open and close.
    """
    top = 0.62  # gantry beam height above the table, m
    world.add_geom(name="gantry_beam", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, -0.30, top + 0.05], size=[0.55, 0.02, 0.02], rgba=[0.55, 0.57, 0.6, 1], **_VISUAL)
    for sx in (-0.56, 0.56):
        world.add_geom(name=f"gantry_post_{'l' if sx < 0 else 'r'}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[sx, -0.30, top / 2], size=[0.02, 0.02, top / 2 + 0.05], rgba=[0.55, 0.57, 0.6, 1], **_VISUAL)
    lo, hi = np.array(cfg.reach_min), np.array(cfg.reach_max)
    tool_len = 0.12  # wrist axis to tcp, m

    cx = world.add_body(name="carriage_x", pos=[0, 0, top])
    cx.add_joint(name="arm_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], range=[lo[0], hi[0]], limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=40, armature=1.0)
    cx.add_geom(name="carriage_x_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.04, 0.04, 0.02], mass=2.0, rgba=[0.85, 0.45, 0.1, 1], **_VISUAL)
    cy = cx.add_body(name="carriage_y", pos=[0, 0, 0])
    cy.add_joint(name="arm_y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0], range=[lo[1], hi[1]], limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=40, armature=1.0)
    cy.add_geom(name="carriage_y_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.03, 0.03], mass=1.5, rgba=[0.85, 0.45, 0.1, 1], **_VISUAL)
    cz = cy.add_body(name="carriage_z", pos=[0, 0, 0])
    # arm_z is the tcp height above the table; the column hangs down from the beam.
    cz.add_joint(name="arm_z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1], range=[lo[2] - top + tool_len, hi[2] - top + tool_len], limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=40, armature=1.0)
    cz.add_geom(name="column", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, 0.15], size=[0.015, 0.015, 0.15], mass=1.0, rgba=[0.8, 0.8, 0.82, 1], **_VISUAL)
    wrist = cz.add_body(name="wrist", pos=[0, 0, 0])
    wrist.add_joint(name="wrist_tilt", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0], range=[-0.3, 2.4], limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=2, armature=0.05)
    wrist.add_geom(name="wrist_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.025, 0.02, 0], quat=[0.7071, 0, 0.7071, 0], mass=0.5, rgba=[0.3, 0.3, 0.33, 1], **_VISUAL)
    grip = wrist.add_body(name=GRIPPER_BODY, pos=[0, 0, -tool_len])
    grip.add_geom(name="palm", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, 0.06], size=[0.03, 0.012, 0.01], mass=0.3, rgba=[0.2, 0.2, 0.22, 1], **_VISUAL)
    grip.add_site(name=TCP_SITE, pos=[0, 0, 0], size=[0.004, 0, 0])
    for side, sgn in (("left", -1), ("right", 1)):
        finger = grip.add_body(name=f"finger_{side}", pos=[sgn * 0.02, 0, 0.03])
        finger.add_joint(name=f"finger_{side}_joint", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[sgn, 0, 0], range=[0, 0.02], limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=5)
        finger.add_geom(name=f"finger_{side}_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.004, 0.01, 0.03], mass=0.05, rgba=[0.25, 0.25, 0.28, 1], **_VISUAL)

    gains = {"arm_x": 4000, "arm_y": 4000, "arm_z": 6000, "wrist_tilt": 60, "finger_left_joint": 200, "finger_right_joint": 200}
    for joint, kp in gains.items():
        act = spec.add_actuator(name=joint.removesuffix("_joint"), target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=0.0)
    spec.add_sensor(name=BALANCE_SENSOR, type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="load_cell")


def compile_scene(cfg: SceneCfg | None = None) -> tuple[mujoco.MjModel, mujoco.MjSpec]:
    """Compile the bench once; returns the model and the spec it came from (for the MJCF)."""
    spec = build_spec(cfg)
    model = spec.compile()
    return model, spec
