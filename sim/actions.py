"""Atomic actions as the simulated robot and instruments carry them out.

Each action moves the arm (``sim.motion``), lets lab time pass and returns what the actuators
and instruments reported, all through ``sim.physics.BenchPhysics``. A request the hardware
cannot carry out raises ``ActionError`` with a fault code; ``Lab.execute`` turns it into a
faulted ``ActionResult``. The lab does not trust the caller: it re-checks what a real controller
would (is something held, is the grasp point where the object is, is the target in reach),
because the agent's gate may be wrong or bypassed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.bench_services import ServiceActions
from sim.faults import FaultKind
from sim.grasp import DEFAULT_GRIP_FORCE_N, MAX_GRIP_FORCE_N
from sim.motion import SAFE_Z, ActionError, Motion
from sim.physics import BenchPhysics
from sim.pour_controller import POUR_DRAIN_S, PourController

HAND_ALONG_X_YAW = -math.pi / 2  # tool yaw at which the gripper's long side lies along world x


class LabActions(ServiceActions):
    """The lab's atomic actions, ``do_<name>(**args)``, dispatched by :meth:`run` (the bench's
    services, spare bottles and the lab assistant, are ``sim.bench_services``')."""

    def __init__(self, physics: BenchPhysics):
        self.physics = physics
        self.motion = Motion(physics)

    def run(self, action: dict[str, Any]) -> dict[str, Any]:
        if not isinstance(action, dict) or not isinstance(action.get("action"), str):
            raise ActionError("action.malformed", "expected {\"action\": str, \"args\": {...}}")
        name, args = action["action"], action.get("args") or {}
        fn = getattr(self, f"do_{name}", None)
        if fn is None:
            valid = ", ".join(sorted(n.removeprefix("do_") for n in dir(self) if n.startswith("do_")))
            raise ActionError("action.unknown", f"the lab has no atomic action {name!r}; valid: {valid}")
        try:
            out = fn(**args)
        except TypeError as exc:
            raise ActionError("action.bad_args", f"{name}: {exc}") from None
        # What the hand felt during an action that does not move through ``Motion.follow``
        # (a pour's tilt, a wait): a drop or a slip fails the action too.
        self.motion.check_grip()
        return out

    # ------------------------------------------------------------------ checks

    def _require_held(self, *kinds: str) -> str:
        held = self.physics.holding
        if held is None:
            raise ActionError("gripper.empty", "the gripper holds nothing")
        kind = "tube" if held.startswith("tube_") else held if held in ("probe", "rod") else "beaker"
        if kinds and kind not in kinds:
            raise ActionError("gripper.wrong_object", f"holding {held}, needs a {' or '.join(kinds)}")
        return held

    def _object(self, obj: str) -> None:
        if not self.physics.is_object(obj):
            raise ActionError("object.unknown", f"no object {obj!r} on the bench; see scene_objects()")

    def _radius(self, obj: str) -> float:
        lab = self.physics
        if obj in lab.vessels:
            return lab.vessels[obj].cfg.radius_m
        return next(t.radius_m for t in lab.scene.tools if t.name == obj)

    # ------------------------------------------------------------------ atomic actions

    def do_move_to(self, target: str, at: list[float] | None = None) -> dict[str, Any]:
        self._object(target)
        xy = np.array(at[:2], dtype=float) if at is not None else self.physics.body_pos(target)[:2]
        self.motion.transit(xy, SAFE_Z)
        return {}

    def do_grasp(self, object: str, at: list[float] | None = None, force_n: float | None = None) -> dict[str, Any]:
        """Descend to ``at`` with open fingers, close until each pad presses with ``force_n`` (N,
        default ``DEFAULT_GRIP_FORCE_N``), check the grasp, lift to the transit height.

        The grasp check (both fingers' pads on the object, the opening within
        ``OPENING_TOLERANCE_M`` of its width) fails the action before the arm moves on: the
        fingers open again and the arm lifts away empty.
        """
        lab = self.physics
        self._object(object)
        if not lab.is_graspable(object):
            raise ActionError("grasp.not_graspable", f"{object} cannot be grasped")
        if lab.holding is not None:
            raise ActionError("gripper.full", f"already holding {lab.holding}")
        if at is None:
            raise ActionError("grasp.no_pose", "grasp needs the observed grasp point 'at' [x, y, z]")
        force = DEFAULT_GRIP_FORCE_N if force_n is None else float(force_n)
        if not (math.isfinite(force) and 0 < force <= MAX_GRIP_FORCE_N):
            raise ActionError("action.bad_args", f"grasp force_n must be > 0 and <= {MAX_GRIP_FORCE_N:.0f} N (the hand's continuous force), got {force_n!r}")
        goal = np.asarray(at, dtype=float)
        hand = lab.hand
        hand.open()
        self.motion.transit(goal[:2], goal[2])
        width = 2 * self._radius(object)
        check = hand.close(object, width, force, float(np.linalg.norm(lab.site_pos(f"{object}_grasp") - goal)))
        if check.code is not None:
            hand.open()
            self.motion.move_linear(np.array([goal[0], goal[1], SAFE_Z]))
            raise ActionError(check.code, check.message(object), {"grasp_check": check.to_dict()})
        hand.hold(object, width, force)
        self.motion.move_linear(np.array([goal[0], goal[1], SAFE_Z]))
        return {"grasped": object, "grip_force_n": round(force, 2), "opening_m": round(hand.opening_m(), 4)}

    def do_place(self, location: str, at: list[float] | None = None) -> dict[str, Any]:
        lab = self.physics
        held = self._require_held()
        if location == "home":
            home = lab.home_pos(held)
        elif at is not None:
            home = np.asarray(at, dtype=float)
        else:
            raise ActionError("place.no_pose", f"place at {location!r} needs 'at' [x, y, z] (or location 'home')")
        # Put the object's centre back at home: the tcp goes where it is over the centre now, as
        # the hand's camera sees the object in the hand (a held object may have moved in it;
        # the weld reference holds it at its grasp site).
        offset = (lab.site_pos(f"{held}_grasp") if lab.welds else lab.tcp_pos()) - lab.body_pos(held)
        goal = home + offset + np.array([0, 0, 0.003])
        self.motion.transit(goal[:2], goal[2])
        lab.hand.let_go()
        lab.sync_masses()
        lab.keep_awake_on_pan()
        lab.advance(0.5)
        self.motion.move_linear(np.array([goal[0], goal[1], SAFE_Z]))
        # Retreat out of the camera's view: the agent looks at the bench after a place.
        self.motion.park()
        return {"placed": held, "location": location}

    def _station_for(self, reagent: str) -> str:
        for st in self.physics.scene.stations:
            if st.reagent == reagent:
                return st.name
        stocked = ", ".join(st.reagent for st in self.physics.scene.stations)
        raise ActionError("station.unknown", f"no station holds {reagent!r}; stocked: {stocked}")

    def do_dispense(self, reagent: str, mass_g: float) -> dict[str, Any]:
        lab = self.physics
        held = self._require_held("tube")
        station = self._station_for(reagent)
        nozzle = self.physics.site_pos(f"{station}_nozzle")
        tube = lab.vessels[held]
        if tube.liquid_g > 1e-9 and tube.stock_reagent not in (None, reagent):
            raise ActionError("dispense.wrong_tube", f"{held} holds {tube.stock_reagent}; dispensing {reagent} into it would contaminate both")
        # Bring the tube's mouth just under the nozzle, the hand's long side along the row of
        # stations (turned toward the bottle it would hit it).
        mouth_offset = tube.cfg.height_m / 2 + (lab.body_pos(held)[2] - lab.tcp_pos()[2])
        self.motion.transit(nozzle[:2], nozzle[2] - 0.01 - mouth_offset, yaw=HAND_ALONG_X_YAW)
        if reagent == "water":
            rho = 0.997
            delivered_g = max(0.0, mass_g * (1 + lab.rng.normal(0, 0.01)))
            molar = None
        else:
            dispenser = lab.dispensers[reagent]
            if lab.faults.check(FaultKind.CLOGGED_DISPENSER, f"dispense {reagent}"):
                dispenser.clog()
            try:
                result = dispenser.dispense(g=mass_g)
            except ValueError as exc:
                raise ActionError("dispense.bad_amount", str(exc)) from None
            if result.clogged:
                # The failed stroke primes the line: the next dispense works again.
                dispenser.unclog()
                lab.advance(3.0, physics=False)
                lab.fault_log.append({"kind": FaultKind.CLOGGED_DISPENSER.value, "reagent": reagent, "t_lab": lab.t_lab})
                self.motion.move_linear(np.array([nozzle[0], nozzle[1], SAFE_Z]))
                raise ActionError("dispenser.clogged", f"the {reagent} dispenser delivered nothing (clogged); retry the dispense")
            delivered_g = result.delivered_g
            rho = dispenser.density_g_ml()
            molar = result.molar
        capacity_g = tube.cfg.brim_ml * rho
        spilled = max(0.0, tube.stock_g + delivered_g - capacity_g)
        tube.stock_g += delivered_g - spilled
        lab.spilled_g += spilled
        tube.stock_reagent, tube.stock_molar = reagent, molar
        lab.stock_left_ml[reagent] = max(0.0, lab.stock_left_ml[reagent] - delivered_g / rho)
        lab.advance(3.0, physics=False)  # the dispenser's stroke
        self.motion.move_linear(np.array([nozzle[0], nozzle[1], SAFE_Z]))
        fb: dict[str, Any] = {"dispensed_requested_g": mass_g}
        if spilled > 0:
            fb["overflow"] = True
        return fb

    # ------------------------------------------------------------------ pouring

    def do_pour(self, target: str, mass_g: float, kp: float = 2.0, kd: float = 0.2, pre_stop_g: float = 0.0, approach_tilt_rad: float = 0.0,
                adapt: bool = False, drain_s: float = POUR_DRAIN_S) -> dict[str, Any]:
        """Closed-loop pour on the balance: PD on wrist tilt velocity, tilt back at the target.

        ``omega = kp * e + kd * de/dt`` with ``e = mass_g - pre_stop_g - (balance - start)`` in g
        (so kp is rad/s per g, kd rad/s per g/s); the arm pours about the source's lip, which is
        held ``POUR_CLEARANCE_M`` above the target. At ``e <= 0`` the wrist tilts back to just
        below the flow threshold, lets the lip film drip for ``drain_s`` (at most ``POUR_DRAIN_S``)
        and turns upright. ``adapt``: adaptive PD (the gains re-placed online on the flow gain the
        balance measures, ``FlowGainEstimator``).
        """
        lab = self.physics
        held = self._require_held("tube", "beaker")
        self._object(target)
        dst = lab.vessels.get(target)
        if dst is None or dst.cfg.kind != "beaker" or target == held:
            raise ActionError("pour.bad_target", f"{target} cannot receive liquid; pour into a beaker")
        if not (math.isfinite(mass_g) and mass_g > 0):
            raise ActionError("action.bad_args", f"pour mass_g must be > 0 g, got {mass_g!r}")
        return PourController(self.motion, held, target, mass_g, kp, kd, pre_stop_g, approach_tilt_rad, adapt, drain_s).run()

    # ------------------------------------------------------------------ tools and instruments

    def do_stir(self, target: str, duration_s: float) -> dict[str, Any]:
        lab = self.physics
        self._require_held("rod")
        self._object(target)
        if not (math.isfinite(duration_s) and 0 < duration_s <= 600):
            raise ActionError("action.bad_args", "stir duration_s must be 0..600 s")
        rod_len = next(t.height_m for t in lab.scene.tools if t.name == "rod")
        centre = lab.body_pos(target)
        bottom_z = centre[2] - lab.vessels[target].cfg.height_m / 2 if target in lab.vessels else centre[2]
        self.motion.transit(centre[:2], bottom_z + 0.012 + rod_len - 0.01)
        lab.stir_target, lab.stirring = target, True
        lab.advance(duration_s, physics=False)
        lab.stirring = False
        self.motion.move_linear(np.array([centre[0], centre[1], SAFE_Z]))
        return {"stirred_s": duration_s}

    def _probe_into(self, xy: np.ndarray, bottom_z: float) -> None:
        probe_len = next(t.height_m for t in self.physics.scene.tools if t.name == "probe")
        self.motion.transit(xy, bottom_z + 0.01 + probe_len - 0.01)

    def do_measure(self, target: str, quantities: list[str]) -> dict[str, Any]:
        lab = self.physics
        self._require_held("probe")
        self._object(target)
        v = lab.vessels.get(target)
        if v is None or v.solution is None:
            raise ActionError("measure.bad_target", f"{target} holds no aqueous solution")
        centre = lab.body_pos(target)
        bottom = centre[2] - v.cfg.height_m / 2
        depth = v.solution.volume_ml * 1e-6 / (math.pi * v.cfg.radius_m**2)
        self._probe_into(centre[:2], bottom)
        if depth < 0.01:
            self.motion.move_linear(np.array([centre[0], centre[1], SAFE_Z]))
            raise ActionError("meter.not_immersed", f"the probe junction is not immersed (liquid depth {depth * 100:.1f} cm)")
        lab.meter.immerse(target)
        waited = [0.0]

        def settle(dt: float) -> bool:
            waited[0] += dt
            return not (lab.meter.reading.settled and waited[0] > 5.0) and waited[0] < 90.0

        lab.advance(90.0, physics=False, on_tick=settle)
        r = lab.meter.reading
        lab.meter.withdraw()
        self.motion.move_linear(np.array([centre[0], centre[1], SAFE_Z]))
        out: dict[str, Any] = {"settled": r.settled, "waited_s": round(waited[0], 2), "ph": r.ph, "ec_us_cm": r.ec_us_cm}
        if lab.faults.check(FaultKind.MISSING_READING, f"measure {target}"):
            lab.fault_log.append({"kind": FaultKind.MISSING_READING.value, "t_lab": lab.t_lab})
            raise ActionError("meter.no_reading", "the meter returned no reading (cable or electrode fault); re-seat the probe and measure again")
        if lab.last_measure is not None and lab.faults.check(FaultKind.STUCK_READING, f"measure {target}"):
            # A frozen display: the previous measurement's digits, whatever is in the beaker.
            lab.fault_log.append({"kind": FaultKind.STUCK_READING.value, "t_lab": lab.t_lab})
            out.update(ph=lab.last_measure["ph"], ec_us_cm=lab.last_measure["ec_us_cm"])
        lab.last_measure = {"ph": out["ph"], "ec_us_cm": out["ec_us_cm"]}
        if "ph" not in quantities:
            out.pop("ph")
        if "ec" not in quantities:
            out.pop("ec_us_cm")
        return out

    def do_rinse(self) -> dict[str, Any]:
        lab = self.physics
        self._require_held("probe")
        cup = np.array(lab.scene.rinse_cup_pos)
        self._probe_into(cup, 0.0)
        lab.advance(5.0, physics=False)
        lab.meter.rinse()
        self.motion.move_linear(np.array([cup[0], cup[1], SAFE_Z]))
        return {"rinsed": True}

    def do_tare(self) -> dict[str, Any]:
        """Press the balance's tare key: it zeroes once its reading is stable (up to 10 s)."""
        waited = [0.0]

        def unsettled(dt: float) -> bool:
            # Called before each tick: count only the ticks that ran (at least 1.5 s of them).
            if (waited[0] >= 1.5 - 1e-9 and self.physics.balance.reading.stable) or waited[0] >= 10.0 - 1e-9:
                return False
            waited[0] += dt
            return True

        # Stepped: the load cell reads what stands on the pan now, not a mean from before.
        self.physics.advance(10.0, on_tick=unsettled)
        self.physics.balance.tare()
        return {"tared": True}

    def do_observe(self) -> dict[str, Any]:
        """Let the camera see the bench: with empty hands the arm parks out of view first."""
        if self.physics.holding is None:
            self.motion.park()
        self.physics.advance(0.5, physics=False)
        return {}

    def do_wait(self, duration_s: float) -> dict[str, Any]:
        if not (math.isfinite(duration_s) and 0 <= duration_s <= 3600):
            raise ActionError("action.bad_args", "wait duration must be 0..3600 s")
        self.physics.advance(duration_s, physics=False)
        return {}

    def do_finish(self, report: str = "") -> dict[str, Any]:
        return {"finished": True}


__all__ = ["ActionError", "LabActions"]
