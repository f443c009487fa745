"""Labware definitions: what each piece of glass, tool and station is, and how it is built.

Sizes are those of standard lab glass (Griffin low-form beakers, 16 x 100 mm test tubes), in
metres and millilitres. Each ``add_*`` function puts one item into an ``MjSpec`` world. Every item
the arm may pick up is a free body, so the balance feels it through contact.

Collision bits: bench surfaces (table, balance pan) carry bit 2, labware bit 4, the arm bit 8.
Labware collides with surfaces and the arm, never with other labware (a tube carried past a
bottle should not snag: the gate checks reach instead); stations only register the arm.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco

SURFACE = dict(contype=2, conaffinity=2)
LABWARE = dict(contype=4, conaffinity=2)
STATION = dict(contype=0, conaffinity=8)
VISUAL = dict(contype=0, conaffinity=0)

#: Height of the balance pan's top above the table, m.
BALANCE_TOP_Z = 0.045


@dataclass(frozen=True, kw_only=True)
class VesselCfg:
    """A container, modelled as an open cylinder: a beaker or a test tube.

    Attributes:
        name: Body name and the id the agent uses.
        kind: ``"beaker"`` or ``"tube"``.
        pos: (x, y) of its axis on the bench, m.
        radius_m: Inner radius, m.
        height_m: Inner wall height (the lip), m.
        glass_mass_g: Empty mass, g.
        capacity_ml: Nominal capacity (graduation mark), mL; the brim holds more.
        rgba: Colour.
        graspable: The arm may pick it up.
        outside_friction: Factor on the friction between its outside and the gripper's pads
            (None: the pads' own; a wet tube's is a fraction of it). The agent is not told.
    """

    name: str
    kind: str
    pos: tuple[float, float]
    radius_m: float
    height_m: float
    glass_mass_g: float
    capacity_ml: float
    rgba: tuple[float, float, float, float]
    graspable: bool = True
    outside_friction: float | None = None

    @property
    def brim_ml(self) -> float:
        """Volume to the lip, mL."""
        import math

        return math.pi * self.radius_m**2 * self.height_m * 1e6


_GLASS = (0.55, 0.85, 0.95, 0.55)


def beaker_250ml(name: str = "beaker", pos: tuple[float, float] = (0.0, 0.0)) -> VesselCfg:
    """Griffin low-form 250 mL beaker: 65 mm inside, 95 mm tall, 62 g."""
    return VesselCfg(name=name, kind="beaker", pos=pos, radius_m=0.0325, height_m=0.095, glass_mass_g=62.0, capacity_ml=250.0, rgba=_GLASS)


def beaker_100ml(name: str = "beaker_100", pos: tuple[float, float] = (0.0, 0.0)) -> VesselCfg:
    """Griffin low-form 100 mL beaker: 50 mm inside, 70 mm tall, 38 g."""
    return VesselCfg(name=name, kind="beaker", pos=pos, radius_m=0.025, height_m=0.070, glass_mass_g=38.0, capacity_ml=100.0, rgba=_GLASS)


def beaker_400ml(name: str = "beaker_400", pos: tuple[float, float] = (0.0, 0.0)) -> VesselCfg:
    """Griffin low-form 400 mL beaker: 76 mm inside, 110 mm tall, 130 g."""
    return VesselCfg(name=name, kind="beaker", pos=pos, radius_m=0.038, height_m=0.110, glass_mass_g=130.0, capacity_ml=400.0, rgba=_GLASS)


def beaker_50ml(name: str = "beaker_50", pos: tuple[float, float] = (0.0, 0.0)) -> VesselCfg:
    """Griffin low-form 50 mL beaker: 39 mm inside, 58 mm tall, 26 g (a small sample stands deep
    enough in it for a probe)."""
    return VesselCfg(name=name, kind="beaker", pos=pos, radius_m=0.0195, height_m=0.058, glass_mass_g=26.0, capacity_ml=50.0, rgba=_GLASS)


def test_tube_15ml(name: str, pos: tuple[float, float], rgba: tuple[float, float, float, float]) -> VesselCfg:
    """16 x 100 mm test tube: 15 mL to the mark (20 mL brim), 6 g."""
    return VesselCfg(name=name, kind="tube", pos=pos, radius_m=0.008, height_m=0.10, glass_mass_g=6.0, capacity_ml=15.0, rgba=rgba)


def moved(v: VesselCfg, pos: tuple[float, float]) -> VesselCfg:
    """The same labware at another place."""
    return replace(v, pos=pos)


@dataclass(frozen=True, kw_only=True)
class ToolCfg:
    """A tool the arm picks up from its holder: the water-quality probe or the stirring rod."""

    name: str
    pos: tuple[float, float]
    radius_m: float
    height_m: float
    mass_g: float
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True, kw_only=True)
class StationCfg:
    """A reagent bottle with a bottle-top dispenser and a spout toward the operator.

    Attributes:
        name: Station id (``station_acid``).
        reagent: Canonical reagent name (see ``sim.reagents``).
        label_molar: What the label says, mol/L (``None`` for water).
        pos: (x, y) of the bottle, m.
        rgba: Bottle colour (the lab colour-codes its reagents).
        tube: Id of the tube that belongs to this station.
    """

    name: str
    reagent: str
    label_molar: float | None
    pos: tuple[float, float]
    rgba: tuple[float, float, float, float]

    @property
    def tube(self) -> str:
        return f"tube_{self.name.removeprefix('station_')}"


#: How far the spout reaches toward the operator from the bottle axis, m: the nozzle hangs
#: clear of the tube rack and far enough from the dispenser body for the hand to fit under it.
NOZZLE_REACH_M = 0.06
#: The gripper pads' friction (sliding, torsional, rolling; ``sim/assets/panda/panda.xml``).
PAD_FRICTION = (1.0, 0.005, 0.0001)
PAD_SOLREF, PAD_SOLIMP, PAD_CONDIM = (-250000.0, -8000.0), (0.95, 0.99, 0.001), 4
NOZZLE_Z = 0.15


def add_vessel(world: mujoco.MjsBody, v: VesselCfg, *, z0: float) -> None:
    """A vessel standing at height ``z0`` (table 0, balance pan ``BALANCE_TOP_Z``)."""
    body = world.add_body(name=v.name, pos=[v.pos[0], v.pos[1], z0 + v.height_m / 2 + 0.0005])
    body.add_freejoint(name=f"{v.name}_free")
    # Collision: one solid cylinder (mass lumped, updated at run time as liquid moves).
    geom = body.add_geom(name=f"{v.name}_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[v.radius_m, v.height_m / 2, 0], mass=v.glass_mass_g / 1000.0,
                         rgba=list(v.rgba), **LABWARE)
    if v.outside_friction is not None:
        # A wet outside: its own friction, a fraction of the pads', wins the contact (a pad's
        # priority is 1), with the pads' stiffness and torsional cone (the higher priority's
        # contact parameters are all taken: without them the pads sank into the tube).
        # Against the bench and the rack it slides as easily.
        geom.friction = [f * v.outside_friction for f in PAD_FRICTION]
        geom.priority, geom.condim = 2, PAD_CONDIM
        geom.solref, geom.solimp[:3] = list(PAD_SOLREF), list(PAD_SOLIMP)
    # Visual liquid column, resized as the fill level changes (geom_size at run time).
    body.add_geom(name=f"{v.name}_liquid", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0, 0, -v.height_m / 2 + 0.001], size=[v.radius_m * 0.92, 0.0005, 0], mass=0, rgba=[0.75, 0.9, 1.0, 0.9], **VISUAL)
    body.add_site(name=f"{v.name}_lip", pos=[0, -v.radius_m, v.height_m / 2], group=4)
    body.add_site(name=f"{v.name}_grasp", pos=[0, 0, v.height_m / 2 - 0.01], group=4)


def add_station(world: mujoco.MjsBody, st: StationCfg) -> None:
    """Bottle, bottle-top dispenser and the spout whose nozzle a held tube is brought under."""
    body = world.add_body(name=st.name, pos=[st.pos[0], st.pos[1], 0])
    body.add_geom(name=f"{st.name}_bottle", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0, 0, 0.07], size=[0.035, 0.07, 0], rgba=list(st.rgba), **STATION)
    body.add_geom(name=f"{st.name}_dispenser", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, 0.16], size=[0.018, 0.018, 0.02], rgba=[0.9, 0.9, 0.9, 1], **STATION)
    body.add_geom(name=f"{st.name}_spout", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, -0.01, 0.17, 0, -NOZZLE_REACH_M, NOZZLE_Z + 0.012], size=[0.004, 0, 0], rgba=[0.85, 0.85, 0.88, 1], **VISUAL)
    body.add_site(name=f"{st.name}_nozzle", pos=[0, -NOZZLE_REACH_M, NOZZLE_Z], group=4)


def add_tool(world: mujoco.MjsBody, t: ToolCfg) -> None:
    """A tool standing upright in its holder."""
    body = world.add_body(name=t.name, pos=[t.pos[0], t.pos[1], t.height_m / 2 + 0.0005])
    body.add_freejoint(name=f"{t.name}_free")
    body.add_geom(name=f"{t.name}_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[t.radius_m, t.height_m / 2, 0], mass=t.mass_g / 1000.0, rgba=list(t.rgba), **LABWARE)
    body.add_site(name=f"{t.name}_grasp", pos=[0, 0, t.height_m / 2 - 0.01], group=4)
    body.add_site(name=f"{t.name}_tip", pos=[0, 0, -t.height_m / 2], group=4)
    world.add_geom(name=f"{t.name}_holder", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[t.pos[0], t.pos[1], 0.015], size=[t.radius_m + 0.008, 0.015, 0], rgba=[0.3, 0.3, 0.35, 1], **VISUAL)


def add_tube_rack(world: mujoco.MjsBody, tubes: list[VesselCfg]) -> None:
    """A two-tier rack under the tubes: a base plate, a perforated upper plate, end posts."""
    if not tubes:
        return
    xs = [t.pos[0] for t in tubes]
    y = tubes[0].pos[1]
    cx, half = (min(xs) + max(xs)) / 2, (max(xs) - min(xs)) / 2 + 0.03
    grey = [0.25, 0.28, 0.32, 1]
    world.add_geom(name="tube_rack", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[cx, y, 0.004], size=[half, 0.02, 0.004], rgba=grey, **VISUAL)
    world.add_geom(name="tube_rack_upper", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[cx, y, 0.045], size=[half, 0.02, 0.002], rgba=grey, **VISUAL)
    for side, x in (("l", cx - half + 0.003), ("r", cx + half - 0.003)):
        world.add_geom(name=f"tube_rack_post_{side}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[x, y, 0.025], size=[0.003, 0.02, 0.02], rgba=grey, **VISUAL)
