"""Atomic actions as the simulated robot and instruments carry them out.

Each action moves the arm through MuJoCo, lets lab time pass and returns what the actuators
and instruments reported. A request the hardware cannot carry out raises ``ActionError`` with a
fault code; ``Lab.execute`` turns it into a faulted ``ActionResult``. The lab does not trust
the caller: it re-checks what a real controller would (is something held, is the grasp point
where the object is), because the agent's gate may be wrong or bypassed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from sim.pouring import PourModel

if TYPE_CHECKING:
    from sim.lab import Lab

ARM_SPEED_M_S = 0.25
TILT_SPEED_RAD_S = 1.2
GRASP_TOLERANCE_M = 0.015
SAFE_Z = 0.30  # transit height of the tcp, m


class ActionError(Exception):
    """A fault reported by the robot or an instrument."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


class LabActions:
    def __init__(self, lab: "Lab"):
        self.lab = lab
        self.stir_target: str | None = None

    def run(self, action: dict[str, Any]) -> dict[str, Any]:
        if not isinstance(action, dict) or not isinstance(action.get("action"), str):
            raise ActionError("action.malformed", "expected {\"action\": str, \"args\": {...}}")
        name, args = action["action"], action.get("args") or {}
        fn = getattr(self, f"do_{name}", None)
        if fn is None:
            raise ActionError("action.unknown", f"the lab has no atomic action {name!r}")
        try:
            return fn(**args)
        except TypeError as exc:
            raise ActionError("action.bad_args", f"{name}: {exc}") from None

    # ------------------------------------------------------------------ motion primitives

    def _tcp(self) -> np.ndarray:
        return self.lab.data.site_xpos[self.lab._tcp].copy()

    def _move_linear(self, goal: np.ndarray, tilt: float | None = None) -> None:
        """Straight-line tcp motion at ARM_SPEED_M_S, then settle; raises if it cannot get there."""
        lab = self.lab
        lo, hi = np.array(lab.cfg.scene.reach_min), np.array(lab.cfg.scene.reach_max)
        if np.any(goal < lo - 1e-6) or np.any(goal > hi + 1e-6):
            raise ActionError("motion.unreachable", f"target {np.round(goal, 3).tolist()} m is outside the workspace")
        start = self._tcp()
        dist = float(np.linalg.norm(goal - start))
        duration = max(dist / ARM_SPEED_M_S, lab.cfg.control_dt_s)
        t = [0.0]
        tilt0 = float(lab.data.qpos[lab.model.joint("wrist_tilt").qposadr[0]])

        def tick(dt: float) -> None:
            t[0] += dt
            a = min(t[0] / duration, 1.0)
            s = a * a * (3 - 2 * a)  # smoothstep: zero velocity at both ends
            p = start + s * (goal - start)
            lab.set_arm_targets(*p, None if tilt is None else tilt0 + s * (tilt - tilt0))

        lab._advance(duration + 0.3, on_tick=tick)
        err = float(np.linalg.norm(self._tcp() - goal))
        if err > 0.01:
            raise ActionError("motion.tracking", f"arm stopped {err * 1000:.0f} mm from its target (collision or overload)")

    def _transit(self, xy: np.ndarray, z: float) -> None:
        """Lift to the transit height, travel, descend."""
        here = self._tcp()
        if here[2] < SAFE_Z - 0.01:
            self._move_linear(np.array([here[0], here[1], SAFE_Z]))
        self._move_linear(np.array([xy[0], xy[1], SAFE_Z]))
        self._move_linear(np.array([xy[0], xy[1], z]))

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
            raise ActionError("object.unknown", f"no object {obj!r} on the bench")

    # ------------------------------------------------------------------ atomic actions

    def do_move_to(self, target: str, at: list[float] | None = None) -> dict[str, Any]:
        self._object(target)
        xy = np.array(at[:2]) if at is not None else self.lab.data.xpos[self.lab._bid[target]][:2]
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
        self._transit(goal[:2], goal[2])
        true_point = self._site(f"{object}_grasp")
        miss = float(np.linalg.norm(true_point - goal))
        if miss > GRASP_TOLERANCE_M:
            self._move_linear(np.array([goal[0], goal[1], SAFE_Z]))
            raise ActionError("grasp.missed", f"closed on air: nothing within {GRASP_TOLERANCE_M * 1000:.0f} mm of the grasp point")
        self._attach(object)
        lab._advance(0.5)  # fingers close
        self._move_linear(np.array([goal[0], goal[1], SAFE_Z]))
        return {"grasped": object}

    def _attach(self, obj: str) -> None:
        lab = self.lab
        m, d = lab.model, lab.data
        eq = lab._eq[obj]
        g, o = lab._bid["gripper"], lab._bid[obj]
        # relpose of body2 (object) in body1 (gripper) frame, so the weld holds it where it is.
        rg, ro = d.xmat[g].reshape(3, 3), d.xmat[o].reshape(3, 3)
        rel_pos = rg.T @ (d.xpos[o] - d.xpos[g])
        rel_rot = rg.T @ ro
        quat = np.zeros(4)
        import mujoco

        mujoco.mju_mat2Quat(quat, rel_rot.flatten())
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
            raise ActionError("place.no_pose", f"place at {location!r} needs 'at' [x, y, z]")
        # The tcp sits at the object's grasp site; put the object's centre back at home.
        offset = self._site(f"{held}_grasp") - lab.data.xpos[lab._bid[held]]
        goal = home + offset + np.array([0, 0, 0.003])
        self._transit(goal[:2], goal[2])
        lab.data.eq_active[lab._eq[held]] = 0
        lab.holding = None
        lab._sync_masses()
        lab._advance(0.5)
        self._move_linear(np.array([goal[0], goal[1], SAFE_Z]))
        return {"placed": held, "location": location}

    def _station_for(self, reagent: str) -> str:
        for st in self.lab.cfg.scene.stations:
            if st.reagent == reagent:
                return st.name
        raise ActionError("station.unknown", f"no station holds {reagent!r}")

    def do_dispense(self, reagent: str, mass_g: float) -> dict[str, Any]:
        lab = self.lab
        held = self._require_held("tube")
        station = self._station_for(reagent)
        nozzle = self._site(f"{station}_nozzle")
        # Bring the tube's mouth under the nozzle.
        mouth_offset = lab.data.site(f"{held}_lip").xpos[2] - self._tcp()[2]
        self._transit(nozzle[:2], nozzle[2] - 0.01 - mouth_offset)
        tube = lab.vessels[held]
        if reagent == "water":
            rho = 0.997
            delivered_g = mass_g * (1 + lab.rng.normal(0, 0.01))
            molar = None
        else:
            dispenser = lab.dispensers[reagent]
            result = dispenser.dispense(g=mass_g)
            if result.clogged:
                lab._advance(3.0)
                raise ActionError("dispenser.clogged", f"the {reagent} dispenser delivered nothing")
            delivered_g = result.delivered_g
            rho = dispenser.density_g_ml()
            molar = result.molar
        capacity_g = tube.cfg.capacity_ml * rho
        spilled = max(0.0, tube.stock_g + delivered_g - capacity_g)
        tube.stock_g += delivered_g - spilled
        tube.stock_reagent, tube.stock_molar = reagent, molar
        lab.stock_left_ml[reagent] = max(0.0, lab.stock_left_ml[reagent] - delivered_g / rho)
        lab._sync_masses()
        lab._advance(3.0)  # the dispenser's stroke
        self._move_linear(np.array([nozzle[0], nozzle[1], 0.30]))
        fb = {"dispensed_requested_g": mass_g}
        if spilled > 0:
            fb["overflow"] = True
        return fb

    def do_pour(self, target: str, mass_g: float, kp: float = 2.0, kd: float = 0.2, pre_stop_g: float = 0.0) -> dict[str, Any]:
        """Closed-loop pour on the balance: PD on wrist tilt velocity, tilt back at the target."""
        lab = self.lab
        held = self._require_held("tube", "beaker")
        self._object(target)
        dst = lab.vessels.get(target)
        if dst is None or dst.solution is None:
            raise ActionError("pour.bad_target", f"{target} cannot receive liquid")
        src = lab.vessels[held]
        lip = lab.data.site(f"{target}_lip").xpos.copy()
        above = np.array([lip[0], lip[1] - dst.cfg.radius_m * 0.5, lip[2] + 0.06 + src.cfg.height_m * 0.5])
        self._transit(above[:2], above[2])
        model = PourModel(height_m=src.cfg.height_m, radius_m=src.cfg.radius_m)
        tilt_j = lab.model.joint("wrist_tilt").qposadr[0]
        start_reading = lab.balance.reading.value_g or 0.0
        state = {"tilt": float(lab.data.qpos[tilt_j]), "prev_err": None, "poured": 0.0, "in_air": [], "t": 0.0, "done": False}
        fall_s = model.free_fall_s(0.06)
        max_tilt = lab.robot_limits()["max_tilt_rad"]
        lab.balance.set_filter_mode("dosing")

        def tick(dt: float) -> bool:
            state["t"] += dt
            reading = (lab.balance.reading.value_g or 0.0) - start_reading
            err = mass_g - pre_stop_g - reading
            if state["prev_err"] is None:
                state["prev_err"] = err
            derr = (err - state["prev_err"]) / dt
            state["prev_err"] = err
            dry = state["tilt"] >= max_tilt - 1e-3 and state.get("dry_s", 0.0) > 2.0
            if err <= 0 or src.liquid_g <= 1e-6 or dry or state["t"] > 60:
                state["done"] = True
            omega = -TILT_SPEED_RAD_S if state["done"] else float(np.clip(kp * err + kd * derr, 0.05, TILT_SPEED_RAD_S))
            state["tilt"] = float(np.clip(state["tilt"] + omega * dt, 0.0, max_tilt))
            lab.data.ctrl[lab._act["wrist_tilt"]] = state["tilt"]
            actual_tilt = float(lab.data.qpos[tilt_j])
            flow = model.outflow_g_s(actual_tilt, src.liquid_g)
            state["dry_s"] = state.get("dry_s", 0.0) + dt if flow <= 1e-6 else 0.0
            out = min(flow * dt, src.liquid_g)
            if out > 0:
                self._remove(src, out)
                state["in_air"].append([fall_s, out, src.stock_reagent, src.stock_molar])
            landed = 0.0
            for parcel in state["in_air"]:
                parcel[0] -= dt
            while state["in_air"] and state["in_air"][0][0] <= 0:
                _, g, reagent, molar = state["in_air"].pop(0)
                self._deliver(dst, g, reagent, molar)
                landed += g
                state["poured"] += g
            lab._stream_g_s = landed / dt
            lab._sync_masses()
            return not (state["done"] and actual_tilt < 0.05 and not state["in_air"])

        lab._advance(90.0, on_tick=tick)
        lab._stream_g_s = 0.0
        lab.balance.set_filter_mode("normal")
        lab.data.ctrl[lab._act["wrist_tilt"]] = 0.0
        lab._advance(1.0)
        self._move_linear(np.array([above[0], above[1], SAFE_Z]), tilt=0.0)
        return {"poured_target_g": mass_g}

    def _remove(self, src: Any, g: float) -> None:
        if src.solution is not None:
            frac = g / src.solution.mass_g
            src.solution = src.solution.scaled(1 - frac) if hasattr(src.solution, "scaled") else src.solution
        else:
            src.stock_g = max(0.0, src.stock_g - g)

    def _deliver(self, dst: Any, g: float, reagent: str | None, molar: float | None) -> None:
        before = dst.solution.copy()
        if reagent is None or reagent == "water":
            dst.solution.add("water", g=g)
        else:
            dst.solution.add(reagent, molar=molar, g=g)
        dst.mixing.add(before)

    def do_stir(self, target: str, duration_s: float) -> dict[str, Any]:
        lab = self.lab
        self._require_held("rod")
        self._object(target)
        rim = lab.data.site(f"{target}_lip").xpos.copy()
        rod_len = next(t.height_m for t in lab.cfg.scene.tools if t.name == "rod")
        centre = lab.data.xpos[lab._bid[target]]
        bottom_z = centre[2] - lab.vessels[target].cfg.height_m / 2
        self._transit(centre[:2], bottom_z + 0.012 + rod_len - 0.01)
        del rim
        self.stir_target, lab.stirring = target, True
        lab._advance(duration_s, physics=False)
        lab.stirring = False
        self._move_linear(np.array([centre[0], centre[1], SAFE_Z]))
        return {"stirred_s": duration_s}

    def _probe_into(self, target: str | None, xy: np.ndarray, bottom_z: float) -> None:
        probe_len = next(t.height_m for t in self.lab.cfg.scene.tools if t.name == "probe")
        self._transit(xy, bottom_z + 0.01 + probe_len - 0.01)

    def do_measure(self, target: str, quantities: list[str]) -> dict[str, Any]:
        lab = self.lab
        self._require_held("probe")
        self._object(target)
        v = lab.vessels.get(target)
        if v is None or v.solution is None:
            raise ActionError("measure.bad_target", f"{target} holds no solution")
        centre = lab.data.xpos[lab._bid[target]].copy()
        bottom = centre[2] - v.cfg.height_m / 2
        depth = v.solution.volume_ml * 1e-6 / (math.pi * v.cfg.radius_m**2)
        self._probe_into(target, centre[:2], bottom)
        if depth < 0.01:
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
        out: dict[str, Any] = {"settled": r.settled, "waited_s": round(waited[0], 2)}
        if "ph" in quantities:
            out["ph"] = r.ph
        if "ec" in quantities:
            out["ec_us_cm"] = r.ec_us_cm
        return out

    def do_rinse(self) -> dict[str, Any]:
        lab = self.lab
        self._require_held("probe")
        cup = np.array(lab.cfg.scene.rinse_cup_pos)
        self._probe_into(None, cup, 0.0)
        lab._advance(5.0, physics=False)
        lab.meter.rinse()
        self._move_linear(np.array([cup[0], cup[1], SAFE_Z]))
        return {"rinsed": True}

    def do_tare(self) -> dict[str, Any]:
        self.lab._advance(1.5, physics=False)
        self.lab.balance.tare()
        return {"tared": True}

    def do_observe(self) -> dict[str, Any]:
        self.lab._advance(0.5, physics=False)
        return {}

    def do_wait(self, duration_s: float) -> dict[str, Any]:
        if not (0 <= duration_s <= 3600):
            raise ActionError("action.bad_args", "wait duration must be 0..3600 s")
        self.lab._advance(duration_s, physics=False)
        return {}

    def do_finish(self, report: str = "") -> dict[str, Any]:
        return {"finished": True}
