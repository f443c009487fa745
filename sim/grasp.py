"""The hand: the Panda's gripper closes on labware with a set force and holds it by friction.

The fingers carry rubber pads (``sim/assets/panda/panda.xml``), are coupled by a joint equality
and driven by one servo on the tendon that averages them, as in MuJoCo Menagerie's Panda. A
grasp sets that servo's set-point inside the object by ``force / GRIP_STIFFNESS_N_M``, so each
pad squeezes with the force the skill asked for; what holds the object is the pads' friction
and nothing else. Too little force, a bad pose or a knock makes it slip, turn in the hand or
fall, and the lab tells it the way a bench does:

- after closing, the **grasp check**: both fingers' pads touch the object and the fingers
  stopped at an opening consistent with the object's width (Franka's ``grasp(width, epsilon)``);
  otherwise ``grasp.missed`` / ``grasp.blocked`` / ``grasp.one_finger``, before the arm moves on;
- while it holds, the **hold watch**: the pads losing the object (the fingers close on air) is a
  drop (``object.dropped``); the object moving in the hand by more than ``SLIP_TOLERANCE_M`` or
  turning by more than ``TURN_TOLERANCE_RAD`` (what the hand camera of a lab robot measures) is
  a slip (``grasp.slipped``). Either stops the motion.

``GripCfg.model = "weld"`` keeps the old weld grasp (the object welded to the hand where it is,
its mass capped at 70 g, carried transits played back kinematically): the reference of
``labconsole bench grasp`` and nothing else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import mujoco
import numpy as np

#: Each pad's stiffness against the object, N/m: the tendon servo's kp (2000) halved, because
#: the tendon averages the two fingers (the stiffness that held a 250 g beaker in a 90 degree tilt).
GRIP_STIFFNESS_N_M = 1000.0
#: The Franka Hand's continuous grasping force, N (each pad presses this hard at most).
MAX_GRIP_FORCE_N = 70.0
#: A grasp without a force closes with this, N: what a person would set for glassware.
DEFAULT_GRIP_FORCE_N = 20.0
#: How far the fingers may stop from the object's width and still hold it, m (Franka's epsilon).
OPENING_TOLERANCE_M = 0.004
#: Closing speed of each finger, m/s (the Franka Hand's is 0.1 at most).
CLOSING_SPEED_M_S = 0.08
#: After the fingers stop, let the squeeze settle this long before checking, s.
SQUEEZE_SETTLE_S = 0.2
#: How far the held object may move in the hand, m, and turn, rad, before it counts as slipping.
SLIP_TOLERANCE_M = 0.006
TURN_TOLERANCE_RAD = math.radians(8.0)
#: Ticks in a row with no pad on the object before it counts as dropped (a pad chatters).
DROP_TICKS = 3
OPEN_M = 0.04  # each finger's travel, m (80 mm between the pads)
#: How far from the object's grasp point the weld reference closes on air, m (its only check).
WELD_MISS_M = 0.015
#: A held object is never heavier than this in the weld reference: a heavy body on a weld at the
#: 4 ms step made the constraint blow up (a 180 g beaker did), kg.
WELD_CARRY_KG = 0.07


#: What the gripper's datasheet promises the agent (``robot_limits()["gripper"]``): a rubber pad
#: on glass at 0.8 (the pads here grip at 1.0: a datasheet is conservative), the pads' torsional
#: lever against a load turning about the pinch axis (0.004 m a pad; 0.0045 measured), and the
#: accelerations of a carry (a pour's tap shakes a tube at up to 4 g, for 0.6 s).
DATASHEET = {"max_force_n": MAX_GRIP_FORCE_N, "default_force_n": DEFAULT_GRIP_FORCE_N, "pad_friction": 0.8, "pad_torsion_m": 0.004,
             "carry_accel_g": 0.5, "max_opening_m": 2 * 0.04, "grasp_below_top_m": 0.01}


def gripper_datasheet() -> dict[str, float]:
    """The gripper's published figures (a copy): forces in N, lengths in m."""
    return dict(DATASHEET)


@dataclass(frozen=True, kw_only=True)
class GripCfg:
    """How the hand holds, and the solver settings that make friction hold (chosen from the
    sweep in docs/simulator.md, ``labconsole bench grasp --sweep``).

    Attributes:
        model: ``"friction"`` (pads, the default) or ``"weld"`` (the benchmark's reference).
        cone: MuJoCo friction cone, ``"elliptic"`` or ``"pyramidal"``.
        impratio: Frictional-to-normal constraint impedance ratio (elliptic cones hold better
            with it > 1: less creep).
        noslip_iterations: MuJoCo's NoSlip post-pass iterations while the hand holds something
            (0 when it holds nothing: the pass costs time and only matters under a grip).
        heavy_noslip_iterations: The same while it holds something wider than ``wide_m``: a
            filled beaker crept up to 12 um/s without it (an empty 100 mL one 5.7), 0.02 with 2
            iterations; a tube or a tool creeps < 0.5 um/s without (and a trial carries those),
            so the pass is kept for the beakers.
        multiccd: Several contact points per convex pair (the pads' faces on a cylinder); on
            by default in MuJoCo 4 (a disable flag).
    """

    model: Literal["friction", "weld"] = "friction"
    cone: Literal["elliptic", "pyramidal"] = "elliptic"
    impratio: float = 30.0
    noslip_iterations: int = 0
    heavy_noslip_iterations: int = 2
    wide_m: float = 0.03
    multiccd: bool = True
    #: None: discrete for friction grasps, implicitfast for the weld (the sweep tries others).
    integrator: Literal["discrete", "implicitfast"] | None = None

    @classmethod
    def weld_reference(cls) -> "GripCfg":
        """The lab as it was before friction grasps: welds, pyramidal cones, implicitfast."""
        return cls(model="weld", cone="pyramidal", impratio=1.0)

    def apply(self, spec: mujoco.MjSpec) -> None:
        """Write the solver settings into a bench spec (its arm already attached)."""
        opt = spec.option
        opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if self.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
        opt.impratio = self.impratio
        # The discrete integrator solves the constraints in the same metric as the servos'
        # implicit damping (M + hD). With implicitfast the contact solve ignores that damping,
        # and a beaker held by the pads slid 3 mm along them in a 10 cm move at 0.2 m/s,
        # whatever its mass or the friction (docs/simulator.md, the grasp sweep).
        weld = self.model == "weld"
        integrator = self.integrator or ("implicitfast" if weld else "discrete")
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST if integrator == "implicitfast" else mujoco.mjtIntegrator.mjINT_DISCRETE
        if weld:
            # The weld reference's fingers are visual, as they were.
            for geom in spec.geoms:
                if geom.name.startswith("panda/finger_") and geom.contype:
                    geom.contype = geom.conaffinity = 0
        multiccd = int(mujoco.mjtDisableBit.mjDSBL_MULTICCD)
        opt.disableflags = opt.disableflags & ~multiccd if self.multiccd else opt.disableflags | multiccd


@dataclass(frozen=True)
class GraspCheck:
    """What the hand found after closing on an object (its own sensing: encoders, pad contact).

    Attributes:
        code: None when the object is held; else the fault code.
        opening_m: Distance between the pads, m.
        expected_m: The object's width, m.
        left, right: Whether each finger's pads touch the object.
    """

    code: str | None
    opening_m: float
    expected_m: float
    left: bool
    right: bool

    def to_dict(self) -> dict[str, Any]:
        return {"opening_m": round(self.opening_m, 4), "expected_m": round(self.expected_m, 4), "left_pad": self.left, "right_pad": self.right}

    def message(self, obj: str) -> str:
        mm = f"the fingers stopped at {self.opening_m * 1000:.1f} mm ({obj} is {self.expected_m * 1000:.1f} mm)"
        return {
            "grasp.missed": f"closed on air: {mm}; observe and grasp at the object's grasp point",
            "grasp.blocked": f"the fingers stopped wide: {mm}; something is in the way or the object is askew",
            "grasp.one_finger": f"only the {'left' if self.left else 'right'} finger touches {obj} ({mm}); the grasp would not hold",
        }.get(self.code or "", mm)


@dataclass
class Grip:
    """The hand's hold on one object: what it closed with and where the object sat in the hand."""

    obj: str
    force_n: float
    expected_m: float
    rel_pos: np.ndarray  # object centre in the gripper frame at closing, m
    rel_axis: np.ndarray  # object's own z axis in the gripper frame at closing
    lost_ticks: int = 0
    slip_m: float = 0.0
    turn_rad: float = 0.0


class Hand:
    """The gripper of one bench: close with a force, check, watch the hold, let go.

    Args:
        physics: The bench, a ``sim.physics.BenchPhysics`` (its model, data, ids; it calls
            :meth:`watch` after each stepped tick). Untyped here: the physics imports this module.
    """

    def __init__(self, physics: Any) -> None:
        self.ph = physics
        m = physics.model
        self.cfg: GripCfg = physics.scene.grip
        self._act = m.actuator("panda/gripper").id
        self._qadr = np.array([m.joint(f"panda/finger_{s}_joint").qposadr[0] for s in ("left", "right")])
        self._gripper = m.body("panda/gripper").id
        finger = {s: m.body(f"panda/finger_{s}").id for s in ("left", "right")}
        self._pad_side = np.full(m.ngeom, -1)
        for g in range(m.ngeom):
            name = m.geom(g).name
            if "_pad" in name:
                self._pad_side[g] = 0 if m.geom_bodyid[g] == finger["left"] else 1
        self._pads = frozenset(int(g) for g in np.nonzero(self._pad_side >= 0)[0])
        self._object_geom = {m.body(m.geom_bodyid[g]).name: g for g in range(m.ngeom) if m.geom(g).name.endswith("_geom")}
        self._body = {name: int(m.geom_bodyid[g]) for name, g in self._object_geom.items()}
        self.grip: Grip | None = None

    def copy_for(self, physics: Any) -> "Hand":
        """This hand's hold, on another bench's copy of the same model (``Lab.clone``)."""
        other = Hand(physics)
        if self.grip is not None:
            g = self.grip
            other.grip = Grip(g.obj, g.force_n, g.expected_m, g.rel_pos.copy(), g.rel_axis.copy(), g.lost_ticks, g.slip_m, g.turn_rad)
        return other

    # ------------------------------------------------------------------ the encoders and pads

    def opening_m(self) -> float:
        """Distance between the pads, m (the fingers' encoders)."""
        return float(self.ph.data.qpos[self._qadr].sum())

    def pads_on(self, obj: str) -> tuple[bool, bool]:
        """Whether the left and the right finger's pads touch ``obj`` now."""
        d = self.ph.data
        n = d.ncon
        if n == 0:
            return False, False
        geoms = d.contact.geom[:n]
        target = self._object_geom[obj]
        side = self._pad_side
        hits = np.concatenate([side[geoms[:, 0]][geoms[:, 1] == target], side[geoms[:, 1]][geoms[:, 0] == target]])
        return bool(np.any(hits == 0)), bool(np.any(hits == 1))

    def set_point(self, each_m: float) -> None:
        """The finger servo's set-point: each finger this far from the centre, m."""
        lo, hi = self.ph.model.actuator_ctrlrange[self._act]
        self.ph.data.ctrl[self._act] = float(np.clip(each_m, lo, hi))

    # ------------------------------------------------------------------ closing and opening

    def open(self, *, wait: bool = True) -> None:
        """Open the fingers fully; with ``wait`` let them get there (stepped, as they move)."""
        self.set_point(OPEN_M)
        if wait and self.opening_m() < 2 * OPEN_M - 0.002:
            travel = 2 * OPEN_M - self.opening_m()
            self.ph.advance(travel / (2 * CLOSING_SPEED_M_S) + 0.1)

    def close(self, obj: str, width_m: float, force_n: float, miss_m: float) -> GraspCheck:
        """Close on ``obj`` (``width_m`` wide) until each pad presses with ``force_n``; check.

        The set-point moves in at the closing speed to ``width / 2 - force / stiffness``: the
        fingers stop where they meet the object and the servo's error is the squeeze. The weld
        reference closes the fingers to the object's width and checks only ``miss_m`` (how far
        the grasp point lies from the object's, m) against ``WELD_MISS_M``, as it always did.
        """
        ph = self.ph
        if self.cfg.model == "weld":
            if miss_m > WELD_MISS_M:
                return GraspCheck("grasp.missed", 0.0, width_m, False, False)
            # The fingers to the object's width, just clear of it: the weld holds, not the pads.
            self.set_point(width_m / 2 + 0.001)
            ph.advance(0.5)
            return GraspCheck(None, width_m, width_m, True, True)
        goal = width_m / 2 - force_n / GRIP_STIFFNESS_N_M
        start = self.opening_m() / 2
        step = CLOSING_SPEED_M_S * ph.control_dt_s
        where = [start]

        def ramp(dt: float) -> None:
            where[0] = max(goal, where[0] - step)
            self.set_point(where[0])

        ph.advance((start - goal) / CLOSING_SPEED_M_S, on_tick=ramp)
        self.set_point(goal)
        ph.advance(SQUEEZE_SETTLE_S)
        opening = self.opening_m()
        left, right = self.pads_on(obj)
        if opening < width_m - OPENING_TOLERANCE_M:
            code = "grasp.missed"
        elif opening > width_m + OPENING_TOLERANCE_M:
            code = "grasp.blocked"
        elif not (left and right):
            code = "grasp.missed" if not (left or right) else "grasp.one_finger"
        else:
            code = None
        return GraspCheck(code, opening, width_m, left, right)

    # ------------------------------------------------------------------ holding

    def hold(self, obj: str, width_m: float, force_n: float) -> None:
        """The hand holds ``obj`` now: remember where it sits in the hand, watch it from here."""
        self.ph.holding = obj
        if self.cfg.model == "weld":
            self._weld(obj)
            return
        rel_pos, rel_axis = self._in_hand(obj)
        self.grip = Grip(obj, force_n, width_m, rel_pos, rel_axis)
        wide = width_m > self.cfg.wide_m
        self.ph.model.opt.noslip_iterations = self.cfg.heavy_noslip_iterations if wide else self.cfg.noslip_iterations

    def _weld(self, obj: str) -> None:
        """The weld reference: weld ``obj`` to the gripper where it is now, its carried mass capped
        at ``WELD_CARRY_KG``; its true mass returns in ``sync_masses`` when it is put down."""
        ph = self.ph
        m, d = ph.model, ph.data
        ph._synced.pop(obj, None)
        bid = self._body[obj]
        kg = min(float(m.body_mass[bid]), WELD_CARRY_KG)
        scale = kg / float(m.body_mass[bid])
        m.body_mass[bid] = kg
        m.body_inertia[bid] = np.maximum(m.body_inertia[bid] * scale, 2e-5)
        eq, g = ph._eq[obj], self._gripper
        # relpose of body2 (object) in body1 (gripper) frame, so the weld holds it where it is.
        rg, ro = d.xmat[g].reshape(3, 3), d.xmat[bid].reshape(3, 3)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, (rg.T @ ro).flatten())
        m.eq_data[eq, 0:3] = 0.0
        m.eq_data[eq, 3:6] = rg.T @ (d.xpos[bid] - d.xpos[g])
        m.eq_data[eq, 6:10] = quat
        m.eq_data[eq, 10] = 1.0
        d.eq_active[eq] = 1

    def rebase(self) -> None:
        """Measure slip from where the held object sits now (after a slip was reported)."""
        g = self.grip
        if g is not None:
            g.rel_pos, g.rel_axis = self._in_hand(g.obj)
            g.slip_m = g.turn_rad = 0.0

    def let_go(self) -> None:
        """Open the fingers and forget the hold (the object is wherever it is)."""
        if self.cfg.model == "weld" and self.ph.holding is not None:
            self.ph.data.eq_active[self.ph._eq[self.ph.holding]] = 0
        self.grip = None
        self.ph.holding = None
        self.ph.model.opt.noslip_iterations = 0
        self.set_point(OPEN_M)

    def _in_hand(self, obj: str) -> tuple[np.ndarray, np.ndarray]:
        """The object's centre (m) and its own z axis in the gripper's frame."""
        d = self.ph.data
        o = self._body[obj]
        rg = d.xmat[self._gripper].reshape(3, 3)
        rel = (d.xpos[o] - d.xpos[self._gripper]) @ rg
        axis = d.xmat[o].reshape(3, 3)[:, 2] @ rg
        return rel, axis

    def _touched(self, obj: str) -> bool:
        """Whether any pad touches ``obj`` now (a plain loop: a few contacts, every tick)."""
        d = self.ph.data
        target, pads = self._object_geom[obj], self._pads
        for a, b in d.contact.geom[: d.ncon].tolist():
            if (a == target and b in pads) or (b == target and a in pads):
                return True
        return False

    def watch(self) -> None:
        """After a stepped control tick: has the held object slipped, turned or gone?"""
        g = self.grip
        if g is None:
            return
        g.lost_ticks = 0 if self._touched(g.obj) else g.lost_ticks + 1
        rel, axis = self._in_hand(g.obj)
        dx = rel - g.rel_pos
        slip = math.sqrt(float(dx @ dx))
        if slip > g.slip_m:
            g.slip_m = slip
        turn = math.acos(min(1.0, max(-1.0, float(axis @ g.rel_axis))))
        if turn > g.turn_rad:
            g.turn_rad = turn

    def dropped(self) -> bool:
        """Whether the pads have lost the held object (it is falling or fell)."""
        return self.grip is not None and self.grip.lost_ticks >= DROP_TICKS

    def slipped(self) -> bool:
        """Whether the held object moved or turned in the hand beyond the tolerances."""
        g = self.grip
        return g is not None and (g.slip_m > SLIP_TOLERANCE_M or g.turn_rad > TURN_TOLERANCE_RAD)

    def slip_feedback(self) -> dict[str, Any]:
        """What the hand measured of the hold: the opening and the object's shift in the hand."""
        g = self.grip
        if g is None:
            return {"opening_m": round(self.opening_m(), 4)}
        return {"opening_m": round(self.opening_m(), 4), "slip_mm": round(g.slip_m * 1000, 2), "turned_deg": round(math.degrees(g.turn_rad), 2)}


__all__ = ["Hand", "GripCfg", "GraspCheck", "Grip", "GRIP_STIFFNESS_N_M", "MAX_GRIP_FORCE_N", "DEFAULT_GRIP_FORCE_N", "OPENING_TOLERANCE_M"]
