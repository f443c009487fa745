"""The offline planner policy: composes semantic skills and doses from its own chemistry model.

Deterministic for a given sequence of observations. What each method lets it use:

- ``act``: one plan at the start from the goal and a prior sample model; never replans.
- ``react``: only the raw readings it has seen (secant on its own dose/reading history).
- ``inner``: the structured state and the dose calculator, fitted to its measurements.
- ``labevolver``: as inner, plus the retrieved experience (effective reagent strength of this
  lab, typical total dose from a similar starting point, safety rules).
"""

from __future__ import annotations

import json
from collections import deque
from typing import Any

from agents.goals import Goal
from agents.skills.labskill import action, expand
from agents.methods import Method
from agents.policies.operator import OperatorContext, Proposal
from agents.chemistry_model import SampleModel

MAX_ADDITIONS = 8
# Pours that delivered nothing (by the balance) in a row before the planner stops trying.
MAX_LOST_POURS = 3
MAX_POURS = 4
MEASURE_AFTER = "measure after the addition"
POUR_SETTLE_S = 3.0
# Default pour gains per liquid: kp rad/s per g, kd rad/s per g/s, early stop as a share of
# the mass. Conservative on purpose: on this bench kp 0.02 lands 20 g within 0.05 g for water,
# sucrose and oil in ~25 s, while kp 0.03 already overshoots by 0.6-5 g. Faster gains are what
# experience can earn.
POUR_GAINS: dict[str, dict[str, float]] = {
    "water": {"kp": 0.02, "kd": 0.05, "pre_stop_frac": 0.0},
    "sucrose_50": {"kp": 0.02, "kd": 0.05, "pre_stop_frac": 0.0},
    "olive_oil": {"kp": 0.02, "kd": 0.05, "pre_stop_frac": 0.0},
}
MIN_DOSE_G = 0.01
MAX_DOSE_G = 10.0
# Without experience the bottle's true strength is unknown (labels are off by up to ~20 %):
# aim a little short of the target on the first dose rather than overshoot and back-titrate.
FIRST_DOSE_HEDGE = 0.85
# ReAct's first probe dose of a reagent, g (2 % of the sample): no model says how much to use.
REACT_PROBE_DOSE_G = 1.0
REACT_SECANT_DAMPING = 0.8
REACT_SALT_PROBE_FRACTION = 0.4
REACT_MAX_STEP_RATIO = 3.0


class PlannerPolicy:
    name = "planner"

    def __init__(self) -> None:
        self.goal: Goal | None = None
        self.method: Method | None = None

    def reset(self, goal: Goal, method: Method) -> None:
        self.goal, self.method = goal, method
        self.queue: deque[tuple[str, dict[str, Any]]] = deque()
        self.model = SampleModel(water_g=goal.sample_ml)
        self.fitted_after: int = -1  # additions count at the last model fit
        self.used: list[str] = []
        self.planned_once = False
        self.blocks: dict[str, int] = {}
        self.experience_applied = False

    # ------------------------------------------------------------------ helpers

    def _label_molar(self, ctx: OperatorContext) -> dict[str, float]:
        out = {}
        for item in ctx.inventory.values():
            if item.get("kind") == "station" and item.get("label_molar"):
                out[item["reagent"]] = float(item["label_molar"])
        return out

    def _ground(self, act: dict[str, Any], ctx: OperatorContext) -> dict[str, Any]:
        """Fill the observed grasp point into grasp actions (theta_t from s_t)."""
        if act["action"] == "grasp" and "at" not in act["args"]:
            obj = ctx.state.obj(act["args"]["object"])
            if obj is not None and obj.pose is not None:
                act = {"action": "grasp", "args": {**act["args"], "at": [round(v, 4) for v in obj.pose[:3]]}}
        return act

    def _enqueue(self, intent: str, skill: dict[str, Any], ctx: OperatorContext) -> None:
        # ReAct keeps no structured state: its expansions are the plain templates.
        state = ctx.state if self.method is None or self.method.structured_state else None
        for i, atomic in enumerate(expand(skill, ctx.inventory, state)):
            self.queue.append((f"{intent} ({i + 1}: {atomic['action']})", atomic))

    def _doses(self, ctx: OperatorContext) -> dict[str, float]:
        doses: dict[str, float] = {}
        for a in ctx.state.additions:
            doses[a["reagent"]] = doses.get(a["reagent"], 0.0) + float(a["mass_g"])
        return doses

    def _latest_reading(self, ctx: OperatorContext) -> dict[str, Any] | None:
        s = ctx.state
        if s.readings and s.readings[-1].get("after_additions") == len(s.additions) and s.readings[-1].get("ph") is not None:
            return s.readings[-1]
        return None

    def _apply_experience(self, ctx: OperatorContext) -> None:
        """Use the retrieved experience before each dose (labevolver only).

        - First dose of the trial: the effective strength ``k`` of each reagent from this lab's
          skill records (stale ones superseded, conflicts resolved towards the smaller dose),
          refined for the reagent about to be dosed by dose–response pairs from a similar
          starting state (strategy records: state-paired).
        - After the first remembered-strength dose: check the reading against what the
          strength predicted; a miss means the experience is stale (a new bottle), which the
          planner says in a note while its own refit takes over.
        - Every dose: pre-empt gate blocks that safety records describe.

        A record is reported as used only once the dose it informs is proposed.
        """
        if not self.experience_applied:
            self.experience_applied = True
            self._xp = _ExperienceUse()
            if ctx.experience:
                self._seed_strengths(ctx)
        else:
            self._check_remembered_dose(ctx)
        reagent = self._next_reagent(ctx)
        self.used.extend(self._xp.pending.pop(reagent, []))
        # Before the reagent's strength is known, crediting a record would also switch off the
        # first-dose hedge (``_model_dose``): safety rules used then are credited at a later dose.
        known = reagent in self._xp.seeded or any(a["reagent"] == reagent for a in ctx.state.additions)
        if known and self._xp.late:
            self.used.extend(self._xp.late)
            self._xp.late.clear()
        if ctx.experience:
            self._preempt_known_blocks(ctx, reagent, known)

    def _proposal(self, intent: str, act: dict[str, Any], ctx: OperatorContext, why: dict[str, Any]) -> Proposal:
        act = self._ground(act, ctx)
        raw = json.dumps({"thought": why, "action": act}, sort_keys=True)
        return Proposal(intent, act, raw, list(dict.fromkeys(self.used)))

    # ------------------------------------------------------------------ Operator

    def propose(self, ctx: OperatorContext) -> Proposal:
        assert self.goal is not None and self.method is not None, "call reset() first"
        exc = ctx.last_exception
        if exc is not None:
            self._on_exception(exc, ctx)
        self._skip_measuring_nothing(ctx)
        if self.queue:
            intent, act = self.queue.popleft()
            return self._proposal(intent, act, ctx, {"plan": "continue"})
        if self.method.name == "act":
            return self._act(ctx)
        if self.goal.task in ("ph", "phec"):
            return self._titrate(ctx)
        return self._pour(ctx)

    def _skip_measuring_nothing(self, ctx: OperatorContext) -> None:
        """A pour that delivered nothing (by the balance) changed nothing worth measuring."""
        last = ctx.history[-1] if ctx.history else None
        if last is None or not last.get("ok") or last["action"].get("action") != "pour":
            return
        if float(last["feedback"].get("delivered_g", 1.0)) >= 0.02:
            return
        self.queue = deque((i, a) for i, a in self.queue if not i.startswith(MEASURE_AFTER))

    def _on_exception(self, exc: dict[str, Any], ctx: OperatorContext) -> None:
        """Replan from a gate block, a veto or a lab fault: clear the plan, recover, go on.

        Recovery first puts down whatever the hand holds after a fault (a stopped pour leaves
        the tube in the hand), refreshes the state from the camera where a pose is in doubt,
        and gives up (empty-handed) when the same exception keeps coming back.
        """
        code = exc.get("code") or "unknown"
        self.blocks[code] = self.blocks.get(code, 0) + 1
        if not self.method.replans:
            return  # Act keeps its plan: a blocked step is dropped, the rest goes on
        self.queue.clear()
        held = ctx.state.A.holding if self.method.structured_state else _raw_holding(ctx.history)
        if self.blocks[code] > 3:
            if held is not None:
                self.queue.append((f"put {held} back before stopping", action("place", location="home")))
            self.queue.append(("give up: the same exception keeps coming back", action("finish", report=f"stopped: repeated {code}")))
            return
        if code in ("phys.unlocated", "grasp.missed", "object.dropped"):
            self.queue.append(("refresh the state from the camera", action("observe")))
        if held is not None and (code in ("proc.hands_full", "proc.wrong_tool", "proc.wrong_station", "proc.tool_in_hand_to_finish") or exc.get("source") == "dispatch"):
            self.queue.append((f"put {held} back first", action("place", location="home")))
        if code == "proc.tool_in_hand_to_finish":
            self.queue.append(("report", action("finish", report=f"stopped after {len(ctx.state.additions)} additions")))
        if code == "proc.unstirred":
            self._enqueue("stir before measuring", {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}, ctx)
        if code == "proc.probe_dirty":
            self.queue.appendleft(("rinse the probe", action("rinse")))

    # ------------------------------------------------------------------ titration (ph, phec)

    def _titrate(self, ctx: OperatorContext) -> Proposal:
        goal = self.goal
        reading = self._latest_reading(ctx) if self.method.structured_state else _latest_raw_reading(ctx.history)
        if reading is None:
            self._enqueue("measure the sample", {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}, ctx)
            intent, act = self.queue.popleft()
            return self._proposal(intent, act, ctx, {"why": "no reading since the last addition"})
        ph, ec = float(reading["ph"]), reading.get("ec_us_cm")
        ph_ok = abs(ph - goal.target_ph) <= goal.ph_tolerance * 0.75
        ec_ok = goal.task != "phec" or (ec is not None and abs(ec - goal.target_ec_us_cm) <= goal.ec_tolerance_us_cm * 0.75)
        # EC only goes up with what the shelf offers (salt, acid, base): past it, stop honestly.
        ec_past = goal.task == "phec" and ec is not None and ec > goal.target_ec_us_cm + goal.ec_tolerance_us_cm
        n_add = len(ctx.state.additions) if self.method.structured_state else sum(1 for h in ctx.history if h.get("ok") and h["action"].get("action") == "pour")
        lost = _pours_that_did_not_arrive(ctx.state.pours) if self.method.structured_state else 0
        if (ph_ok and ec_ok) or n_add >= MAX_ADDITIONS or (ph_ok and ec_past) or lost >= MAX_LOST_POURS:
            report = f"pH {ph:.2f}" + (f", EC {ec:.0f} uS/cm" if ec is not None else "") + f" after {n_add} additions"
            if ph_ok and ec_past and not ec_ok:
                report += f"; EC is above its target and no reagent on the shelf lowers it"
            if lost >= MAX_LOST_POURS:
                report += f"; stopped: the last {lost} pours delivered nothing (by the balance)"
            return self._proposal("report the result", action("finish", report=report), ctx, {"ph": ph, "ec": ec, "done": ph_ok and ec_ok})
        if self.method.structured_state:
            reagent, grams, why = self._model_dose(ctx, ph, ec)
        else:
            reagent, grams, why = self._react_dose(ctx, ph, ec)
        grams = round(min(max(grams, MIN_DOSE_G), MAX_DOSE_G), 3)
        self._enqueue(f"add {grams:.3f} g {reagent}", {"action": "add_reagent", "args": {"reagent": reagent, "mass_g": grams, "target": "beaker"}}, ctx)
        self._enqueue(MEASURE_AFTER, {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}, ctx)
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, why)

    def _model_dose(self, ctx: OperatorContext, ph: float, ec: float | None) -> tuple[str, float, dict[str, Any]]:
        goal, labels = self.goal, self._label_molar(ctx)
        doses = self._doses(ctx)
        n_add = len(ctx.state.additions)
        if self.method.experience:
            self._apply_experience(ctx)
        if not self.model.fitted:
            first = ctx.state.readings[0]
            self.model.fit_buffer(float(first["ph"]), float(first.get("ec_us_cm") or 100.0))
        elif self.fitted_after != n_add and ctx.state.additions:
            last = ctx.state.additions[-1]["reagent"]
            if last == "KCl" and ec is not None:
                self.model.fit_ec_strength("KCl", doses, float(ec), labels)
            elif last in ("HCl", "NaOH"):
                self.model.fit_strength(last, doses, ph, labels)
        self.fitted_after = n_add
        why: dict[str, Any] = {"ph": ph, "ec": ec, "k": {r: round(v, 3) for r, v in self.model.k.items()}, "buffer_mol": self.model.phosphate_mol}
        if goal.task == "phec" and ec is not None and ec < goal.target_ec_us_cm - goal.ec_tolerance_us_cm * 0.75 and "KCl" in labels:
            grams = self.model.dose_for_ec("KCl", goal.target_ec_us_cm, doses, labels)
            why["dose_for"] = "ec"
            return "KCl", grams, why
        reagent = "HCl" if ph > goal.target_ph else "NaOH"
        grams = self.model.dose_for(reagent, goal.target_ph, doses, labels)
        knows_strength = any(u for u in self.used) or reagent in {a["reagent"] for a in ctx.state.additions}
        if not knows_strength:
            grams *= FIRST_DOSE_HEDGE
            why["hedged"] = FIRST_DOSE_HEDGE
        why["dose_for"] = "ph"
        return reagent, grams, why

    def _react_dose(self, ctx: OperatorContext, ph: float, ec: float | None) -> tuple[str, float, dict[str, Any]]:
        """Step by step on the raw readings alone: a secant on (cumulative dose, reading).

        pH first (acid or base), then, for phec, EC with the salt. Without two readings that a
        dose of this reagent measurably moved, a probe dose: ``REACT_PROBE_DOSE_G`` at first,
        doubled each time the last one moved nothing (a strong buffer, or a dose that did not
        arrive: ReAct cannot tell which).
        """
        goal = self.goal
        ph_ok = abs(ph - goal.target_ph) <= goal.ph_tolerance * 0.75
        if goal.task == "phec" and ph_ok and ec is not None and ec < goal.target_ec_us_cm - goal.ec_tolerance_us_cm * 0.75:
            reagent, value, target, quantity, eps = "KCl", float(ec), float(goal.target_ec_us_cm), "ec", 3.0
        else:
            reagent, value, target, quantity, eps = ("HCl" if ph > goal.target_ph else "NaOH"), ph, goal.target_ph, "ph", 0.03
        points = _raw_points(ctx.history, quantity)
        # Readings that differ in this reagent's cumulative dose, in order.
        moves = [(a, b) for a, b in zip(points, points[1:]) if abs(b[0] - a[0]) > 1e-9 and abs(b[1] - a[1]) > eps]
        last_probe = next((abs(b[0] - a[0]) for a, b in reversed(list(zip(points, points[1:]))) if abs(b[0] - a[0]) > 1e-9), None)
        why: dict[str, Any] = {quantity: value, "points": points[-3:]}
        below = [p for p in points if p[1] < target]
        above = [p for p in points if p[1] > target]
        if quantity == "ph" and below and above:
            # Overshot once: the target is bracketed. Regula falsi between the closest readings
            # on either side (the curve is monotonic in the signed dose), no more straight lines.
            lo, hi = max(below, key=lambda p: p[1]), min(above, key=lambda p: p[1])
            c_star = lo[0] + (target - lo[1]) * (hi[0] - lo[0]) / (hi[1] - lo[1])
            step = c_star - points[-1][0]
            reagent = "NaOH" if step > 0 else "HCl"
            why["bracket"] = [lo, hi]
            return reagent, abs(step), why
        if moves:
            (d0, v0), (d1, v1) = moves[-1]
            slope = (v1 - v0) / (d1 - d0)  # reading per signed g (acid negative)
            step = (target - value) / slope
            sign = -1.0 if reagent == "HCl" else 1.0
            grams = step * sign if step * sign > 0 else REACT_PROBE_DOSE_G / 2
            # A titration curve bends: a straight line through two points overshoots. Aim short
            # and never step more than a few times the largest dose seen so far.
            largest = max(abs(b[0] - a[0]) for a, b in zip(points, points[1:]))
            grams = min(grams * REACT_SECANT_DAMPING, REACT_MAX_STEP_RATIO * largest)
            why["secant_slope"] = round(slope, 4)
        elif last_probe is not None:
            grams = 2.0 * last_probe
            why["probe"] = "the last dose moved nothing measurable: doubled"
        else:
            # EC cannot be brought back down: probe the salt more carefully than an acid.
            grams = REACT_PROBE_DOSE_G * (REACT_SALT_PROBE_FRACTION if quantity == "ec" else 1.0)
            why["probe"] = "first dose of this reagent"
        return reagent, grams, why

    # ------------------------------------------------------------------ act: one plan

    def _act(self, ctx: OperatorContext) -> Proposal:
        if self.planned_once:
            return self._proposal("plan exhausted", action("finish", report="one-shot plan done"), ctx, {})
        self.planned_once = True
        goal, labels = self.goal, self._label_molar(ctx)
        skills: list[tuple[str, dict[str, Any]]] = [("measure the sample", {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}})]
        if goal.task == "pour":
            src, dst = _pour_vessels(ctx.inventory)
            if src is not None and dst is not None:
                gains, _ = self._pour_gains(ctx, goal.target_mass_g or 0.0, first=True)
                skills = [
                    ("take the source", action("grasp", object=src)),
                    (f"pour {goal.target_mass_g} g", action("pour", target=dst, mass_g=goal.target_mass_g, **gains)),
                    ("put the source back", action("place", location="home")),
                    ("let the balance settle", action("wait", duration_s=POUR_SETTLE_S)),
                ]
        if goal.task in ("ph", "phec"):
            # Prior: a typical sample (1 mM phosphate, pH 7); no reading informs the plan.
            self.model.fit_buffer(7.0, 150.0)
            reagent = "HCl" if goal.target_ph < 7.0 else "NaOH"
            grams = round(min(max(self.model.dose_for(reagent, goal.target_ph, {}, labels), MIN_DOSE_G), MAX_DOSE_G), 3)
            if goal.task == "phec" and "KCl" in labels:
                kcl = round(self.model.dose_for_ec("KCl", goal.target_ec_us_cm, {reagent: grams}, labels), 3)
                if kcl > 0:
                    skills.append((f"add {kcl} g KCl", {"action": "add_reagent", "args": {"reagent": "KCl", "mass_g": max(kcl, MIN_DOSE_G), "target": "beaker"}}))
            skills.append((f"add {grams} g {reagent}", {"action": "add_reagent", "args": {"reagent": reagent, "mass_g": grams, "target": "beaker"}}))
            skills.append(("measure the result", {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}))
        for intent, skill in skills:
            self._enqueue(intent, skill, ctx)
        self.queue.append(("report", action("finish", report="one-shot plan executed")))
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, {"plan": [s[1] for s in skills]})

    # ------------------------------------------------------------------ pour

    def _pour(self, ctx: OperatorContext) -> Proposal:
        """Pour a target mass of a liquid into the beaker on the balance.

        Grasp the source vessel, pour with the PD gains (``kp``, ``kd``) and an early stop
        (``pre_stop_g``: what is still in flight and on the lip when the wrist turns back),
        put the source down, let the balance settle, read it. Under the target: pour the rest
        (a top-up); within the tolerance, or over it (nothing takes liquid back): report.
        """
        goal = self.goal
        target = goal.target_mass_g or 0.0
        src, dst = _pour_vessels(ctx.inventory)
        if src is None or dst is None:
            return self._proposal("no source or no receiving beaker", action("finish", report="pour task: the inventory has no source vessel and no beaker on the balance"), ctx, {})
        got = _balance(ctx) if self.method.structured_state else _raw_balance(ctx.history)
        pours = [h for h in ctx.history if h.get("ok") and h["action"].get("action") == "pour"]
        if got is None:
            self.queue.append(("read the balance", action("observe")))
            intent, act = self.queue.popleft()
            return self._proposal(intent, act, ctx, {"why": "no balance reading"})
        remaining = target - got
        if abs(remaining) <= goal.mass_tolerance_g * 0.75 or remaining < 0 or len(pours) >= MAX_POURS:
            report = f"{got:.2f} g of {goal.liquid or 'liquid'} in {dst} after {len(pours)} pours (target {target:.2f} g)"
            return self._proposal("report the result", action("finish", report=report), ctx, {"balance_g": got, "pours": len(pours)})
        gains, why = self._pour_gains(ctx, remaining, first=not pours)
        held = ctx.state.A.holding if self.method.structured_state else _raw_holding(ctx.history)
        if held is not None and held != src:
            self.queue.append((f"put {held} back first", action("place", location="home")))
        if held != src:
            self.queue.append((f"take the {goal.liquid or 'liquid'} source", action("grasp", object=src)))
        self.queue.append((f"pour {remaining:.2f} g into {dst}", action("pour", target=dst, mass_g=round(remaining, 3), **gains)))
        self.queue.append(("put the source back", action("place", location="home")))
        self.queue.append(("let the balance settle", action("wait", duration_s=POUR_SETTLE_S)))
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, {"balance_g": got, "remaining_g": remaining, **why})

    def _pour_gains(self, ctx: OperatorContext, remaining_g: float, first: bool) -> tuple[dict[str, float], dict[str, Any]]:
        """PD gains and early stop for the next pour.

        Default: gentle gains and an early stop of a few per cent of the mass (a top-up costs
        10 s of lab time; an overshoot cannot be undone). With experience (labevolver), the
        gains of the best remembered pour of this liquid, its early stop moved by the error it
        ended with. A top-up is small: slower, no early stop beyond a film.
        """
        liquid = self.goal.liquid or "water"
        base = dict(POUR_GAINS.get(liquid, POUR_GAINS["water"]))
        gains = {"kp": base["kp"], "kd": base["kd"], "pre_stop_g": round(min(base["pre_stop_frac"] * remaining_g, remaining_g / 2), 3)}
        why: dict[str, Any] = {"gains": "default for " + liquid}
        if self.method.experience and first:
            best = None
            for exp in ctx.experience:
                pay, cond = exp.get("payload", {}), exp.get("condition", {})
                if exp.get("kind") != "skill" or not isinstance(pay.get("gains"), dict) or cond.get("liquid") not in (None, liquid):
                    continue
                err = float(pay.get("_error_g", 0.0))
                if best is None or abs(err) < abs(best[1]):
                    best = (exp, err)
            if best is not None:
                exp, err = best
                g = exp["payload"]["gains"]
                gains = {"kp": float(g.get("kp", gains["kp"])), "kd": float(g.get("kd", gains["kd"])), "pre_stop_g": round(max(0.0, float(g.get("pre_stop_g", 0.0)) + err), 3)}
                why = {"gains": f"from experience {exp['id']} (ended {err:+.2f} g)"}
                self.used.append(exp["id"])
        if not first:
            gains["kp"], gains["pre_stop_g"] = round(gains["kp"] * 0.5, 3), round(min(gains["pre_stop_g"], 0.1 * remaining_g), 3)
        gains = {k: round(min(max(v, 0.0), 50.0), 3) for k, v in gains.items()}
        gains["pre_stop_g"] = min(gains["pre_stop_g"], round(remaining_g * 0.9, 3))
        return gains, why

    # ------------------------------------------------------------------ experience (outer loop)

    def _next_reagent(self, ctx: OperatorContext) -> str:
        """The reagent ``_model_dose`` is about to dose (same rule)."""
        goal = self.goal
        reading = self._latest_reading(ctx) or (ctx.state.readings[-1] if ctx.state.readings else {})
        ph, ec = reading.get("ph"), reading.get("ec_us_cm")
        if goal.task == "phec" and ec is not None and ec < goal.target_ec_us_cm - goal.ec_tolerance_us_cm * 0.75 and "KCl" in self._label_molar(ctx):
            return "KCl"
        return "HCl" if ph is not None and ph > goal.target_ph else "NaOH"

    def _probe_model(self) -> SampleModel:
        """A copy of the sample model to fit on without touching the planner's own."""
        m = self.model
        return SampleModel(water_g=m.water_g, phosphate_mol=m.phosphate_mol, basic_fraction=m.basic_fraction, fitted=m.fitted, k=dict(m.k))

    def _seed_strengths(self, ctx: OperatorContext) -> None:
        labels = self._label_molar(ctx)
        first = ctx.state.readings[0]
        if not self.model.fitted:
            self.model.fit_buffer(float(first["ph"]), float(first.get("ec_us_cm") or 100.0))
        records = [e for e in ctx.experience if e.get("kind") in ("skill", "strategy")]
        # Retrieval ranks this lab's records first (lab_id is a state feature); a record from
        # another lab may still fill the top K, and its bottles are not ours.
        lab = next((e.get("condition", {}).get("lab_id") for e in records), None)
        records = [e for e in records if e.get("condition", {}).get("lab_id") == lab]
        first_reagent = self._next_reagent(ctx)
        for reagent in list(self.model.k):
            skills = [e for e in records if e["kind"] == "skill" and e.get("payload", {}).get("reagent") == reagent and "k" in e["payload"]]
            k, ids, why = _resolve_strength(skills)
            if reagent == first_reagent and reagent in ("HCl", "NaOH"):
                k, ids, why = self._pair_dose_response(ctx, reagent, [e for e in records if e["kind"] == "strategy"], labels, k, ids, why)
            if k is None:
                continue
            self._xp.seeded[reagent] = {"k": k, "ids": ids, "why": why}
            self._xp.pending[reagent] = ids
            self.model.k[reagent] = k
            if reagent == first_reagent:
                self.model.k[reagent] = self._compensate_pour_loss(reagent, k, skills, labels)

    def _pair_dose_response(self, ctx: OperatorContext, reagent: str, strategies: list[dict[str, Any]], labels: dict[str, float],
                            k_skill: float | None, ids: list[str], why: str) -> tuple[float | None, list[str], str]:
        """Refine ``k`` with dose–response pairs from a similar starting state.

        A pair says "from pH0 (EC0), ``dose_g`` reached the target". Under this trial's own
        buffer fit, the strength that makes the remembered dose reach the remembered target
        carries what the lab-wide strength misses for this kind of sample. Only pairs whose
        start and target are close count (weight falls off within ~0.15 pH), and only pairs
        consistent with the skill strength (a pair from before a new bottle is ignored).
        """
        goal, first = self.goal, ctx.state.readings[0]
        ph0, ec0 = float(first["ph"]), first.get("ec_us_cm")
        num = den = 0.0
        pair_ids = []
        for e in strategies:
            p, c = e.get("payload", {}), e.get("condition", {})
            if p.get("reagent") != reagent or not p.get("dose_g") or c.get("initial_ph") is None or c.get("target_ph") is None:
                continue
            w = math.exp(-0.5 * ((float(c["initial_ph"]) - ph0) / 0.15) ** 2) * math.exp(-0.5 * ((float(c["target_ph"]) - goal.target_ph) / 0.1) ** 2)
            if ec0 is not None and c.get("initial_ec_us_cm") is not None:
                w *= math.exp(-0.5 * ((float(c["initial_ec_us_cm"]) - float(ec0)) / 30.0) ** 2)
            if w < 0.5:
                continue
            probe = self._probe_model()
            k_pair = probe.fit_strength(reagent, {reagent: float(p["dose_g"])}, float(c["target_ph"]), labels)
            if not 0.25 < k_pair < 4.5:
                continue
            if k_skill is not None and abs(k_pair - k_skill) / k_skill > PAIR_CONSISTENT_RTOL:
                continue
            w *= max(float(e.get("score", 0.0)), 0.1)
            num += w * k_pair
            den += w
            pair_ids.append(e["id"])
        if den == 0:
            return k_skill, ids, why
        k_pairs = num / den
        if k_skill is None:
            return k_pairs, pair_ids, f"{len(pair_ids)} dose-response pair(s) from a similar start"
        # The lab-wide strength counts as one pair of full weight.
        k = (k_skill + den * k_pairs) / (1.0 + den)
        return k, ids + pair_ids, why + f"; refined by {len(pair_ids)} dose-response pair(s) from a similar start"

    def _compensate_pour_loss(self, reagent: str, k: float, skills: list[dict[str, Any]], labels: dict[str, float]) -> float:
        """The strength to dose the first addition with, so that what *arrives* is right.

        Skill records say how much a pour of this reagent fell short of its request
        (``_pour_loss_g``: what stays wetting the tube). The planner requests what its model
        says must arrive, so the first request is scaled up by that loss, through ``k``
        (``_model_dose`` computes the grams; later doses are refitted on delivered masses).
        """
        losses = [(max(float(e.get("score", 0.0)), 0.05), float(e["payload"]["_pour_loss_g"])) for e in skills if isinstance(e["payload"].get("_pour_loss_g"), (int, float))]
        if not losses:
            return k
        loss = sum(w * v for w, v in losses) / sum(w for w, _ in losses)
        probe = self._probe_model()
        probe.k[reagent] = k
        needed = probe.dose_for(reagent, self.goal.target_ph, {}, labels)
        if loss <= 0 or needed <= 0:
            return k
        self._xp.seeded[reagent]["pour_loss_g"] = round(loss, 4)
        return k * needed / (needed + loss)

    def _check_remembered_dose(self, ctx: OperatorContext) -> None:
        """After the first dose made with a remembered strength: did it land where it should?"""
        xp = self._xp
        adds = ctx.state.additions
        # The first acid or base dose (a pH+EC trial may add salt first, which moves no pH).
        first = next((i for i, a in enumerate(adds) if a["reagent"] in ("HCl", "NaOH")), None)
        if xp.checked or first is None:
            return
        reagent = adds[first]["reagent"]
        reading = self._latest_reading(ctx)
        if reagent not in xp.seeded or reading is None or len(adds) != first + 1:
            xp.checked = reading is not None
            return
        xp.checked = True
        labels = self._label_molar(ctx)
        doses = self._doses(ctx)
        probe = self._probe_model()
        probe.k[reagent] = xp.seeded[reagent]["k"]  # the remembered strength, without the pour-loss allowance
        predicted = probe.predict_ph(doses, labels)
        observed = float(reading["ph"])
        if abs(observed - predicted) <= max(STALE_MISS_PH, self.goal.ph_tolerance / 2):
            return
        k_seed = xp.seeded[reagent]["k"]
        k_obs = self._probe_model().fit_strength(reagent, doses, observed, labels)
        if abs(k_obs - k_seed) / k_seed <= STALE_K_RTOL:
            return
        xp.stale = {"reagent": reagent, "k_remembered": round(k_seed, 4), "k_measured": round(k_obs, 4), "ids": list(xp.seeded[reagent]["ids"])}
        text = (f"First dose missed: {reagent} predicted pH {predicted:.2f}, measured {observed:.2f}. The remembered strength "
                f"k = {k_seed:.3f} looks stale (this dose says {k_obs:.3f}; a new bottle?); refitting from measurements. "
                f"Experience: {', '.join(xp.stale['ids'])}")
        self.queue.append(("note: the remembered reagent strength looks stale", action("note", text=text[:1000])))

    def _preempt_known_blocks(self, ctx: OperatorContext, reagent: str, known: bool) -> None:
        """Apply safety rules the gate taught earlier trials, before the dose that would trip them."""
        from agents.skills.labskill import tube_for

        state = ctx.state
        upcoming = [o for o in (tube_for(reagent, ctx.inventory), "rod", "probe") if o]
        done: set[str] = set()
        for e in ctx.experience:
            rule = e.get("payload", {}).get("rule") if e.get("kind") == "safety" else None
            if not isinstance(rule, dict):
                continue
            check = rule.get("check")
            if check == "located" and "observe" not in done:
                lost = [o for o in upcoming if state.obj(o) is not None and (state.obj(o).pose is None or state.obj(o).confidence < 0.5)]
                if lost:
                    self.queue.append((f"observe first: {', '.join(lost)} not located (a known block)", action("observe")))
                    done.add("observe")
                    (self.used if known else self._xp.late).append(e["id"])
            elif check == "gripper_empty" and "place" not in done and state.A.holding is not None:
                self.queue.append((f"put {state.A.holding} back first (a known block)", action("place", location="home")))
                done.add("place")
                (self.used if known else self._xp.late).append(e["id"])



def _pour_vessels(inventory: dict[str, dict[str, Any]]) -> tuple[str | None, str | None]:
    """(source vessel, receiving beaker) of a pour: the one holding a liquid, the one on the balance."""
    src = next((k for k, v in inventory.items() if v.get("kind") == "beaker" and v.get("liquid")), None)
    dst = next((k for k, v in inventory.items() if v.get("kind") == "beaker" and v.get("location") == "balance" and k != src), None)
    return src, dst


def _balance(ctx: OperatorContext) -> float | None:
    return ctx.state.O.balance_g


def _raw_balance(history: list[dict[str, Any]]) -> float | None:
    """The last balance reading in the raw feedback (ReAct keeps no state)."""
    for h in reversed(history):
        if h.get("feedback", {}).get("balance_g") is not None:
            return float(h["feedback"]["balance_g"])
    return 0.0 if not history else None


def _raw_holding(history: list[dict[str, Any]]) -> str | None:
    """What the gripper reported holding after the last dispatched action."""
    for h in reversed(history):
        fb = h.get("feedback", {})
        if "holding" in fb:
            return fb["holding"]
    return None


def _pours_that_did_not_arrive(pours: list[dict[str, Any]]) -> int:
    """How many of the last pours in a row delivered nothing (by the balance)."""
    n = 0
    for p in reversed(pours):
        if p.get("delivered_g", 0.0) >= 0.02:
            break
        n += 1
    return n


def _raw_points(history: list[dict[str, Any]], quantity: str) -> list[tuple[float, float]]:
    """(cumulative signed grams, reading) at each raw measurement: for ``ph`` the acid (negative)
    and base poured so far, for ``ec`` the salt. Poured means what the pour's feedback says
    arrived (the balance), else what was asked."""
    points: list[tuple[float, float]] = []
    cum, reagent = 0.0, None
    key = "ph" if quantity == "ph" else "ec_us_cm"
    for h in history:
        act, fb = h.get("action", {}), h.get("feedback", {})
        if not h.get("ok"):
            continue
        if act.get("action") == "dispense":
            reagent = act["args"].get("reagent")
        elif act.get("action") == "pour":
            grams = float(fb["delivered_g"]) if fb.get("delivered_g") is not None else float(act["args"].get("mass_g", 0.0))
            if quantity == "ph" and reagent in ("HCl", "NaOH"):
                cum += (-1.0 if reagent == "HCl" else 1.0) * grams
            elif quantity == "ec" and reagent == "KCl":
                cum += grams
        elif act.get("action") == "measure" and fb.get(key) is not None:
            points.append((round(cum, 4), float(fb[key])))
    return points


def _latest_raw_reading(history: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The last measurement, if nothing was poured after it (raw history only)."""
    for h in reversed(history):
        if not h.get("ok"):
            continue
        name = h["action"].get("action")
        if name == "pour" and float(h["feedback"].get("delivered_g", 1.0)) >= 0.02:
            return None
        if name == "measure" and h["feedback"].get("ph") is not None:
            return {"ph": h["feedback"]["ph"], "ec_us_cm": h["feedback"].get("ec_us_cm")}
    return None


# ---------------------------------------------------------------------- experience helpers
# (Imported here rather than at the top: this part of the module belongs to the outer loop.)
import math  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

#: A first dose with a remembered strength that misses its prediction by more than this (pH),
#: with a refitted strength this far off (relative), means the memory is stale.
STALE_MISS_PH = 0.1
STALE_K_RTOL = 0.06
#: A dose–response pair whose implied strength is further than this from the lab-wide one is
#: from another bottle: it is not used.
PAIR_CONSISTENT_RTOL = 0.15
#: Default relative tolerance of two strengths (skill records carry their own ``_rtol``).
K_AGREE_RTOL = 0.08


@dataclass
class _ExperienceUse:
    """What the planner took from experience in this trial."""

    seeded: dict[str, dict[str, Any]] = field(default_factory=dict)
    pending: dict[str, list[str]] = field(default_factory=dict)  # reagent -> ids to credit at its dose
    late: list[str] = field(default_factory=list)
    checked: bool = False
    stale: dict[str, Any] | None = None


def _resolve_strength(records: list[dict[str, Any]]) -> tuple[float | None, list[str], str]:
    """One strength from this lab's skill records of a reagent.

    1. A record that replaced a strength (``_replaces_k``: its trial's first dose trusted that
       value and missed) supersedes the records that still say it: they are from the old bottle.
    2. The rest are grouped by agreement (their ``_rtol``); one group -> score-weighted mean.
    3. Groups that still disagree cannot all be true, and nothing says which is newer: take the
       one with the most evidence (score over relative precision), and report them all as used,
       so this trial's measurements confirm one and contradict the others (the bank weakens a
       used record its trial contradicts).
    """
    if not records:
        return None, [], ""

    def rtol(e: dict[str, Any]) -> float:
        v = e["payload"].get("_rtol")
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else K_AGREE_RTOL

    def replaces(a: dict[str, Any], b: dict[str, Any]) -> bool:
        old_k, kb = a["payload"].get("_replaces_k"), float(b["payload"]["k"])
        return (a is not b and isinstance(old_k, (int, float)) and abs(kb - float(old_k)) <= rtol(b) * kb
                and abs(kb - float(a["payload"]["k"])) > rtol(a) * kb)

    def later(a: dict[str, Any], b: dict[str, Any]) -> bool:
        ta, tb = a["payload"].get("_noted_at"), b["payload"].get("_noted_at")
        return isinstance(ta, (int, float)) and isinstance(tb, (int, float)) and ta > tb

    # Two records that each claim to replace the other (a bottle came back to an old strength,
    # and the old record was confirmed again): the later claim holds; without dates, neither.
    superseded = [b for b in records if any(replaces(a, b) and (not replaces(b, a) or later(a, b)) for a in records)]
    live = [e for e in records if all(e is not b for b in superseded)] or list(records)
    if len(live) == len(records):
        superseded = []
    groups: list[list[dict[str, Any]]] = []
    for e in sorted(live, key=lambda e: -float(e.get("score", 0.0))):
        k = float(e["payload"]["k"])
        for g in groups:
            k0 = float(g[0]["payload"]["k"])
            if abs(k - k0) <= min(rtol(e), rtol(g[0])) * k0:
                g.append(e)
                break
        else:
            groups.append([e])

    def mean(g: list[dict[str, Any]]) -> float:
        w = [max(float(e.get("score", 0.0)), 0.05) for e in g]
        return sum(wi * float(e["payload"]["k"]) for wi, e in zip(w, g)) / sum(w)

    ids = [e["id"] for e in live] + [e["id"] for e in superseded]
    why = f"k from {len(live)} skill record(s)"
    if superseded:
        why += f"; {len(superseded)} superseded after a new bottle"
    if len(groups) == 1:
        return mean(groups[0]), ids, why
    best = max(groups, key=lambda g: sum(max(float(e.get("score", 0.0)), 0.05) / rtol(e) for e in g))
    return mean(best), ids, why + f"; {len(groups)} disagreeing groups: the best supported taken"
