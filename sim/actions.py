"""Atomic actions as the simulated robot and instruments carry them out.

Each action moves the arm through MuJoCo, lets lab time pass and returns what the actuators
and instruments reported. A request the hardware cannot carry out raises ``ActionError`` with a
fault code; ``Lab.execute`` turns it into a faulted ``ActionResult``. The lab does not trust
the caller: it re-checks what a real controller would (is something held, is the grasp point
where the object is, is the target in reach), because the agent's gate may be wrong or bypassed.

Motions are joint-space trajectories from IK (``sim.robot``) executed on the arm's position
servos; a contact between the arm and anything but what it holds stops the motion and is
reported as ``motion.collision``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.faults import FaultKind
from sim.pouring import PourModel, critical_tilt_rad
from sim.robot import SPEED_MARGIN, JOINT_SPEED_RAD_S, Unreachable, tool_rotation

if TYPE_CHECKING:
    from sim.lab import Lab, Vessel

ARM_SPEED_M_S = 0.25  # tcp speed limit for lab work (Franka allows 1.7 m/s; glassware does not)
TILT_SPEED_RAD_S = 1.2
GRASP_TOLERANCE_M = 0.015
TRACKING_TOLERANCE_M = 0.01
SAFE_Z = 0.30  # transit height of the tcp, m
HAND_ALONG_X_YAW = -math.pi / 2  # tool yaw at which the gripper's long side lies along world x
# Lip above the target's rim while pouring, m: high enough that the hand, which swings below the
# grasp point past 90 degrees of tilt, clears the balance.
POUR_CLEARANCE_M = 0.05
POUR_DRAIN_S = 1.5  # hold just below the flow threshold after a pour so the lip film drips in, s
POUR_TIMEOUT_S = 60.0


class ActionError(Exception):
    """A fault reported by the robot or an instrument.

    Attributes:
        code: Machine-readable fault code (``grasp.missed``).
        feedback: What the hardware reported before the fault (merged into the result).
    """

    def __init__(self, code: str, message: str, feedback: dict[str, Any] | None = None):
        super().__init__(message)
        self.code = code
        self.feedback = feedback or {}


class LabActions:
    """The lab's atomic actions, ``do_<name>(**args)``, dispatched by :meth:`run`."""

    def __init__(self, lab: "Lab"):
        self.lab = lab
        self.stir_target: str | None = None

    def run(self, action: dict[str, Any]) -> dict[str, Any]:
        if not isinstance(action, dict) or not isinstance(action.get("action"), str):
            raise ActionError("action.malformed", "expected {\"action\": str, \"args\": {...}}")
        name, args = action["action"], action.get("args") or {}
        fn = getattr(self, f"do_{name}", None)
        if fn is None:
            valid = ", ".join(sorted(n.removeprefix("do_") for n in dir(self) if n.startswith("do_")))
            raise ActionError("action.unknown", f"the lab has no atomic action {name!r}; valid: {valid}")
        try:
            return fn(**args)
        except TypeError as exc:
            raise ActionError("action.bad_args", f"{name}: {exc}") from None

    # ------------------------------------------------------------------ motion primitives

    def _tcp(self) -> np.ndarray:
        return self.lab.data.site_xpos[self.lab._tcp].copy()

    def _yaw(self) -> float:
        r = self.lab.data.site_xmat[self.lab._tcp].reshape(3, 3)
        return math.atan2(r[1, 0], r[0, 0])

    def _follow(self, traj: Any, *, on_tick: Any = None) -> None:
        """Run a joint trajectory on the servos, stopping at the first collision."""
        lab = self.lab
        t = [0.0]
        hit: list[tuple[str, str]] = []
        # Contacts that exist before the motion (the arm resting where a collision stopped it)
        # do not stop it again: that is how the agent backs out.
        already = set(lab.arm_contacts())

        def tick(dt: float) -> bool:
            contacts = [c for c in lab.arm_contacts() if c not in already]
            if contacts:
                hit.extend(contacts)
                lab.hold_arm()
                return False
            t[0] += dt
            lab.hold_arm(traj.at(t[0]))
            if on_tick is not None:
                on_tick(dt)
            return True

        lab._advance(traj.duration_s + 0.25, on_tick=tick)
        if hit:
            lab._advance(0.2)
            arm_part, other = hit[0]
            raise ActionError("motion.collision", f"the arm ({arm_part.removeprefix('panda/')}) hit {other}; the motion was stopped", {"collision": [arm_part, other]})

    def _move_linear(self, goal: np.ndarray, tilt: float = 0.0, yaw: float | None = None) -> None:
        """Straight-line tcp motion at up to ARM_SPEED_M_S, tool down (tilted by ``tilt``)."""
        lab = self.lab
        yaw = self._yaw() if yaw is None else yaw
        start = self._tcp()
        dist = float(np.linalg.norm(goal - start))
        try:
            traj = lab.kin.line(lab.arm_q(), goal, tool_rotation(tilt, yaw), min_duration_s=1.5 * dist / ARM_SPEED_M_S)
        except Unreachable as exc:
            raise ActionError("motion.unreachable", f"{exc}; choose a target within robot_limits()['reach_envelope']") from None
        self._follow(traj)
        err = float(np.linalg.norm(self._tcp() - goal))
        if err > TRACKING_TOLERANCE_M:
            raise ActionError("motion.tracking", f"arm stopped {err * 1000:.0f} mm from its target (collision or overload)")

    def _transit(self, xy: np.ndarray, z: float, *, yaw: float | None = None, check_reach: bool = True) -> None:
        """Lift to the transit height, travel, descend. Reach is checked before the arm moves.

        ``yaw`` turns the hand about the vertical (default: the base's azimuth of the goal).
        """
        lab = self.lab
        goal = np.array([xy[0], xy[1], z], dtype=float)
        yaw = lab.kin.natural_yaw(goal) if yaw is None else yaw
        if check_reach and not lab.kin.reachable(goal, yaw=yaw):
            raise ActionError("motion.unreachable", f"target {np.round(goal, 3).tolist()} m is out of the arm's reach; see robot_limits()['reach_envelope']")
        here = self._tcp()
        if here[2] < SAFE_Z - 0.01:
            self._move_linear(np.array([here[0], here[1], SAFE_Z]))
        self._maybe_drop()
        self._move_linear(np.array([xy[0], xy[1], SAFE_Z]), yaw=yaw)
        if abs(z - SAFE_Z) > 1e-4:
            self._move_linear(goal, yaw=yaw)

    def _park(self) -> None:
        """Joint-space move to the parked pose, folded back over the base: out of the camera's
        view of the labware, so the next frame sees the bench unobstructed."""
        from sim.robot import JointTrajectory

        lab = self.lab
        home = np.asarray(lab.scene.arm.home_q, dtype=float)
        q = lab.arm_q()
        if np.max(np.abs(home - q)) < 1e-3:
            return
        waypoints = np.array([q, home])
        traj = JointTrajectory(waypoints, 1.5 * float(np.max(np.abs(home - q) / (JOINT_SPEED_RAD_S * SPEED_MARGIN))))
        self._follow(traj)

    def _maybe_drop(self) -> None:
        """Fault: the carried object slips out of the gripper while the arm travels."""
        lab = self.lab
        held = lab.holding
        if held is None or not lab.faults.check(FaultKind.DROPPED_OBJECT, f"carry {held}"):
            return
        lab.data.eq_active[lab._eq[held]] = 0
        lab.holding = None
        lab.set_fingers(0.04)
        v = lab.vessels.get(held)
        if v is not None and v.liquid_g > 0:
            # A falling open vessel loses what it held.
            lab.spilled_g += v.liquid_g
            self._remove(v, v.liquid_g)
        lab._sync_masses()
        lab._advance(1.0)
        lab.keep_awake_on_pan()
        lab.fault_log.append({"kind": FaultKind.DROPPED_OBJECT.value, "object": held, "t_lab": lab.t_lab})
        raise ActionError("object.dropped", f"{held} slipped from the gripper; find it with the camera before grasping again", {"dropped": held})

    def _site(self, name: str) -> np.ndarray:
        return self.lab.data.site(name).xpos.copy()

    def _require_held(self, *kinds: str) -> str:
        held = self.lab.holding
        if held is None:
            raise ActionError("gripper.empty", "the gripper holds nothing")
        kind = "tube" if held.startswith("tube_") else held if held in ("probe", "rod") else "beaker"
        if kinds and kind not in kinds:
            raise ActionError("gripper.wrong_object", f"holding {held}, needs a {' or '.join(kinds)}")
        return held

    def _object(self, obj: str) -> None:
        if obj not in self.lab._bid:
            raise ActionError("object.unknown", f"no object {obj!r} on the bench; see scene_objects()")

    def _radius(self, obj: str) -> float:
        lab = self.lab
        if obj in lab.vessels:
            return lab.vessels[obj].cfg.radius_m
        return next(t.radius_m for t in lab.scene.tools if t.name == obj)

    # ------------------------------------------------------------------ atomic actions

    def do_move_to(self, target: str, at: list[float] | None = None) -> dict[str, Any]:
        self._object(target)
        xy = np.array(at[:2], dtype=float) if at is not None else self.lab.data.xpos[self.lab._bid[target]][:2]
        self._transit(xy, SAFE_Z)
        return {}

    def do_grasp(self, object: str, at: list[float] | None = None) -> dict[str, Any]:
        lab = self.lab
        self._object(object)
        if object not in lab._eq:
            raise ActionError("grasp.not_graspable", f"{object} cannot be grasped")
        if lab.holding is not None:
            raise ActionError("gripper.full", f"already holding {lab.holding}")
        if at is None:
            raise ActionError("grasp.no_pose", "grasp needs the observed grasp point 'at' [x, y, z]")
        goal = np.asarray(at, dtype=float)
        lab.set_fingers(0.04)
        self._transit(goal[:2], goal[2])
        true_point = self._site(f"{object}_grasp")
        miss = float(np.linalg.norm(true_point - goal))
        if miss > GRASP_TOLERANCE_M:
            self._move_linear(np.array([goal[0], goal[1], SAFE_Z]))
            raise ActionError("grasp.missed", f"closed on air: nothing within {GRASP_TOLERANCE_M * 1000:.0f} mm of the grasp point")
        lab.set_fingers(self._radius(object))
        lab._advance(0.5)  # fingers close
        lab.lighten_for_carry(object)
        self._attach(object)
        self._move_linear(np.array([goal[0], goal[1], SAFE_Z]))
        return {"grasped": object}

    def _attach(self, obj: str) -> None:
        import mujoco

        lab = self.lab
        m, d = lab.model, lab.data
        eq = lab._eq[obj]
        g, o = lab._bid["panda/gripper"], lab._bid[obj]
        # relpose of body2 (object) in body1 (gripper) frame, so the weld holds it where it is.
        rg, ro = d.xmat[g].reshape(3, 3), d.xmat[o].reshape(3, 3)
        rel_pos = rg.T @ (d.xpos[o] - d.xpos[g])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, (rg.T @ ro).flatten())
        m.eq_data[eq, 0:3] = 0.0
        m.eq_data[eq, 3:6] = rel_pos
        m.eq_data[eq, 6:10] = quat
        m.eq_data[eq, 10] = 1.0
        d.eq_active[eq] = 1
        lab.holding = obj

    def do_place(self, location: str, at: list[float] | None = None) -> dict[str, Any]:
        lab = self.lab
        held = self._require_held()
        if location == "home":
            home = lab._home[held]
        elif at is not None:
            home = np.asarray(at, dtype=float)
        else:
            raise ActionError("place.no_pose", f"place at {location!r} needs 'at' [x, y, z] (or location 'home')")
        # The tcp sits at the object's grasp site; put the object's centre back at home.
        offset = self._site(f"{held}_grasp") - lab.data.xpos[lab._bid[held]]
        goal = home + offset + np.array([0, 0, 0.003])
        self._transit(goal[:2], goal[2])
        lab.data.eq_active[lab._eq[held]] = 0
        lab.holding = None
        lab.set_fingers(0.04)
        lab._sync_masses()
        lab.keep_awake_on_pan()
        lab._advance(0.5)
        self._move_linear(np.array([goal[0], goal[1], SAFE_Z]))
        # Retreat out of the camera's view: the agent looks at the bench after a place.
        self._park()
        return {"placed": held, "location": location}

    def _station_for(self, reagent: str) -> str:
        for st in self.lab.scene.stations:
            if st.reagent == reagent:
                return st.name
        stocked = ", ".join(st.reagent for st in self.lab.scene.stations)
        raise ActionError("station.unknown", f"no station holds {reagent!r}; stocked: {stocked}")

    def do_dispense(self, reagent: str, mass_g: float) -> dict[str, Any]:
        lab = self.lab
        held = self._require_held("tube")
        station = self._station_for(reagent)
        nozzle = self._site(f"{station}_nozzle")
        tube = lab.vessels[held]
        if tube.liquid_g > 1e-9 and tube.stock_reagent not in (None, reagent):
            raise ActionError("dispense.wrong_tube", f"{held} holds {tube.stock_reagent}; dispensing {reagent} into it would contaminate both")
        # Bring the tube's mouth just under the nozzle, the hand's long side along the row of
        # stations (turned toward the bottle it would hit it).
        mouth_offset = tube.cfg.height_m / 2 + (lab.data.xpos[lab._bid[held]][2] - self._tcp()[2])
        self._transit(nozzle[:2], nozzle[2] - 0.01 - mouth_offset, yaw=HAND_ALONG_X_YAW)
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
                lab._advance(3.0, physics=False)
                lab.fault_log.append({"kind": FaultKind.CLOGGED_DISPENSER.value, "reagent": reagent, "t_lab": lab.t_lab})
                self._move_linear(np.array([nozzle[0], nozzle[1], SAFE_Z]))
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
        lab._advance(3.0, physics=False)  # the dispenser's stroke
        self._move_linear(np.array([nozzle[0], nozzle[1], SAFE_Z]))
        fb: dict[str, Any] = {"dispensed_requested_g": mass_g}
        if spilled > 0:
            fb["overflow"] = True
        return fb

    # ------------------------------------------------------------------ pouring

    def do_pour(self, target: str, mass_g: float, kp: float = 2.0, kd: float = 0.2, pre_stop_g: float = 0.0) -> dict[str, Any]:
        """Closed-loop pour on the balance: PD on wrist tilt velocity, tilt back at the target.

        ``omega = kp * e + kd * de/dt`` with ``e = mass_g - pre_stop_g - (balance - start)`` in g
        (so kp is rad/s per g, kd rad/s per g/s); the arm pours about the source's lip, which is
        held ``POUR_CLEARANCE_M`` above the target. At ``e <= 0`` the wrist tilts back to just
        below the flow threshold, lets the lip film drip for ``POUR_DRAIN_S`` and turns upright.
        """
        from sim.pour_skill import PourSkill

        lab = self.lab
        held = self._require_held("tube", "beaker")
        self._object(target)
        dst = lab.vessels.get(target)
        if dst is None or dst.cfg.kind != "beaker" or target == held:
            raise ActionError("pour.bad_target", f"{target} cannot receive liquid; pour into a beaker")
        if not (math.isfinite(mass_g) and mass_g > 0):
            raise ActionError("action.bad_args", f"pour mass_g must be > 0 g, got {mass_g!r}")
        return PourSkill(self, held, target, mass_g, kp, kd, pre_stop_g).run()

    def _remove(self, src: "Vessel", g: float) -> None:
        if src.solution is not None:
            # What is left has the same composition, less of it.
            src.solution = src.solution.scaled(max(src.solution.mass_g - g, 0.0) / src.solution.mass_g)
        elif src.bulk_liquid is not None and src.stock_reagent is None:
            src.bulk_g = max(0.0, src.bulk_g - g)
        else:
            src.stock_g = max(0.0, src.stock_g - g)

    def _deliver(self, dst: "Vessel", g: float, src: "Vessel", template: Any = None) -> None:
        """Add ``g`` of what ``src`` holds to ``dst``.

        ``template`` is the source's solution at the start of the pour (its composition, which
        pouring does not change), for sources that hold a chemistry sample.
        """
        if dst.solution is not None:
            before = dst.solution.copy()
            if template is not None:
                dst.solution.add_solution(template.scaled(g / template.mass_g))
            elif src.stock_reagent in (None, "water"):
                dst.solution.add("water", g=g)
            else:
                dst.solution.add(src.stock_reagent, molar=src.stock_molar, g=g)
            dst.mixing.add(before)
        else:
            # A target without chemistry (the pour scenario) just gains the liquid.
            dst.bulk_liquid = dst.bulk_liquid or src.bulk_liquid or "water"
            dst.bulk_g += g

    # ------------------------------------------------------------------ tools and instruments

    def do_stir(self, target: str, duration_s: float) -> dict[str, Any]:
        lab = self.lab
        self._require_held("rod")
        self._object(target)
        if not (math.isfinite(duration_s) and 0 < duration_s <= 600):
            raise ActionError("action.bad_args", "stir duration_s must be 0..600 s")
        rod_len = next(t.height_m for t in lab.scene.tools if t.name == "rod")
        centre = lab.data.xpos[lab._bid[target]].copy()
        bottom_z = centre[2] - lab.vessels[target].cfg.height_m / 2 if target in lab.vessels else centre[2]
        self._transit(centre[:2], bottom_z + 0.012 + rod_len - 0.01)
        self.stir_target, lab.stirring = target, True
        lab._advance(duration_s, physics=False)
        lab.stirring = False
        self._move_linear(np.array([centre[0], centre[1], SAFE_Z]))
        return {"stirred_s": duration_s}

    def _probe_into(self, xy: np.ndarray, bottom_z: float) -> None:
        probe_len = next(t.height_m for t in self.lab.scene.tools if t.name == "probe")
        self._transit(xy, bottom_z + 0.01 + probe_len - 0.01)

    def do_measure(self, target: str, quantities: list[str]) -> dict[str, Any]:
        lab = self.lab
        self._require_held("probe")
        self._object(target)
        v = lab.vessels.get(target)
        if v is None or v.solution is None:
            raise ActionError("measure.bad_target", f"{target} holds no aqueous solution")
        centre = lab.data.xpos[lab._bid[target]].copy()
        bottom = centre[2] - v.cfg.height_m / 2
        depth = v.solution.volume_ml * 1e-6 / (math.pi * v.cfg.radius_m**2)
        self._probe_into(centre[:2], bottom)
        if depth < 0.01:
            self._move_linear(np.array([centre[0], centre[1], SAFE_Z]))
            raise ActionError("meter.not_immersed", f"the probe junction is not immersed (liquid depth {depth * 100:.1f} cm)")
        lab.meter.immerse(target)
        waited = [0.0]

        def settle(dt: float) -> bool:
            waited[0] += dt
            return not (lab.meter.reading.settled and waited[0] > 5.0) and waited[0] < 90.0

        lab._advance(90.0, physics=False, on_tick=settle)
        r = lab.meter.reading
        lab.meter.withdraw()
        self._move_linear(np.array([centre[0], centre[1], SAFE_Z]))
        out: dict[str, Any] = {"settled": r.settled, "waited_s": round(waited[0], 2), "ph": r.ph, "ec_us_cm": r.ec_us_cm}
        if lab.faults.check(FaultKind.MISSING_READING, f"measure {target}"):
            lab.fault_log.append({"kind": FaultKind.MISSING_READING.value, "t_lab": lab.t_lab})
            raise ActionError("meter.no_reading", "the meter returned no reading (cable or electrode fault); re-seat the probe and measure again")
        if lab._last_measure is not None and lab.faults.check(FaultKind.STUCK_READING, f"measure {target}"):
            # A frozen display: the previous measurement's digits, whatever is in the beaker.
            lab.fault_log.append({"kind": FaultKind.STUCK_READING.value, "t_lab": lab.t_lab})
            out.update(ph=lab._last_measure["ph"], ec_us_cm=lab._last_measure["ec_us_cm"])
        lab._last_measure = {"ph": out["ph"], "ec_us_cm": out["ec_us_cm"]}
        if "ph" not in quantities:
            out.pop("ph")
        if "ec" not in quantities:
            out.pop("ec_us_cm")
        return out

    def do_rinse(self) -> dict[str, Any]:
        lab = self.lab
        self._require_held("probe")
        cup = np.array(lab.scene.rinse_cup_pos)
        self._probe_into(cup, 0.0)
        lab._advance(5.0, physics=False)
        lab.meter.rinse()
        self._move_linear(np.array([cup[0], cup[1], SAFE_Z]))
        return {"rinsed": True}

    def do_tare(self) -> dict[str, Any]:
        self.lab._advance(1.5, physics=False)
        self.lab.balance.tare()
        return {"tared": True}

    def do_observe(self) -> dict[str, Any]:
        """Let the camera see the bench: with empty hands the arm parks out of view first."""
        if self.lab.holding is None:
            self._park()
        self.lab._advance(0.5, physics=False)
        return {}

    def do_wait(self, duration_s: float) -> dict[str, Any]:
        if not (math.isfinite(duration_s) and 0 <= duration_s <= 3600):
            raise ActionError("action.bad_args", "wait duration must be 0..3600 s")
        self.lab._advance(duration_s, physics=False)
        return {}

    def do_finish(self, report: str = "") -> dict[str, Any]:
        return {"finished": True}


def tilt_speed_limit(dq_dtheta: np.ndarray) -> float:
    """Fastest tilt rate (rad/s) that keeps every joint within its planning speed limit."""
    need = np.abs(dq_dtheta)
    with np.errstate(divide="ignore"):
        lim = np.where(need > 1e-9, JOINT_SPEED_RAD_S * SPEED_MARGIN / need, np.inf)
    return float(min(TILT_SPEED_RAD_S, lim.min()))


__all__ = ["ActionError", "LabActions", "critical_tilt_rad", "PourModel"]
