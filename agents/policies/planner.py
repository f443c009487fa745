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
from agents.labskill import action, expand
from agents.methods import Method
from agents.operator import OperatorContext, Proposal
from agents.tools.dose import SampleModel

MAX_ADDITIONS = 8
MIN_DOSE_G = 0.01
MAX_DOSE_G = 10.0
# Without experience the bottle's true strength is unknown (labels are off by up to ~20 %):
# aim a little short of the target on the first dose rather than overshoot and back-titrate.
FIRST_DOSE_HEDGE = 0.85
REACT_PROBE_DOSE_G = 0.3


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
        for i, atomic in enumerate(expand(skill, ctx.inventory)):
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
        """Take the effective strength of each reagent from retrieved skill experience."""
        if self.experience_applied or not ctx.experience:
            return
        self.experience_applied = True
        for reagent in list(self.model.k):
            num = den = 0.0
            ids = []
            for exp in ctx.experience:
                payload = exp.get("payload", {})
                if exp.get("kind") == "skill" and payload.get("reagent") == reagent and "k" in payload:
                    w = max(float(exp.get("score", 0.0)), 0.0) * max(int(payload.get("n", 1)), 1)
                    num += w * float(payload["k"])
                    den += w
                    ids.append(exp["id"])
            if den > 0:
                self.model.k[reagent] = num / den
                self.used.extend(ids)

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
        if self.queue:
            intent, act = self.queue.popleft()
            return self._proposal(intent, act, ctx, {"plan": "continue"})
        if self.method.name == "act":
            return self._act(ctx)
        if self.goal.task in ("ph", "phec"):
            return self._titrate(ctx)
        return self._pour(ctx)

    def _on_exception(self, exc: dict[str, Any], ctx: OperatorContext) -> None:
        code = exc.get("code") or "unknown"
        self.blocks[code] = self.blocks.get(code, 0) + 1
        if not self.method.replans:
            return  # Act keeps its plan: a blocked step is dropped, the rest goes on
        self.queue.clear()
        if self.blocks[code] > 3:
            self.queue.append(("give up: the same exception keeps coming back", action("finish", report=f"stopped: repeated {code}")))
            return
        held = ctx.state.A.holding
        if code in ("phys.unlocated", "grasp.missed"):
            self.queue.append(("refresh the state from the camera", action("observe")))
        if held is not None and code in ("proc.hands_full", "proc.wrong_tool", "proc.wrong_station"):
            self.queue.append((f"put {held} back first", action("place", location="home")))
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
        n_add = len(ctx.state.additions) if self.method.structured_state else sum(1 for h in ctx.history if h.get("ok") and h["action"].get("action") == "pour")
        if (ph_ok and ec_ok) or n_add >= MAX_ADDITIONS:
            report = f"pH {ph:.2f}" + (f", EC {ec:.0f} uS/cm" if ec is not None else "") + f" after {n_add} additions"
            return self._proposal("report the result", action("finish", report=report), ctx, {"ph": ph, "ec": ec, "done": ph_ok and ec_ok})
        if self.method.structured_state:
            reagent, grams, why = self._model_dose(ctx, ph, ec)
        else:
            reagent, grams, why = self._react_dose(ctx, ph)
        grams = round(min(max(grams, MIN_DOSE_G), MAX_DOSE_G), 3)
        self._enqueue(f"add {grams:.3f} g {reagent}", {"action": "add_reagent", "args": {"reagent": reagent, "mass_g": grams, "target": "beaker"}}, ctx)
        self._enqueue("measure after the addition", {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}, ctx)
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

    def _react_dose(self, ctx: OperatorContext, ph: float) -> tuple[str, float, dict[str, Any]]:
        """Secant on the raw (cumulative dose, pH) history; a small probe dose to start."""
        goal = self.goal
        reagent = "HCl" if ph > goal.target_ph else "NaOH"
        points = _raw_titration_points(ctx.history)
        signed = points[-1][0] if points else 0.0
        if len(points) >= 2 and abs(points[-1][1] - points[-2][1]) > 1e-3 and points[-1][0] != points[-2][0]:
            slope = (points[-1][1] - points[-2][1]) / (points[-1][0] - points[-2][0])  # pH per signed g
            step = (goal.target_ph - ph) / slope
            grams = abs(step) if (step > 0) == (reagent == "NaOH") else REACT_PROBE_DOSE_G / 2
        else:
            grams = REACT_PROBE_DOSE_G
        return reagent, grams, {"ph": ph, "secant_points": points[-2:], "cum_signed_g": signed}

    # ------------------------------------------------------------------ act: one plan

    def _act(self, ctx: OperatorContext) -> Proposal:
        if self.planned_once:
            return self._proposal("plan exhausted", action("finish", report="one-shot plan done"), ctx, {})
        self.planned_once = True
        goal, labels = self.goal, self._label_molar(ctx)
        skills: list[tuple[str, dict[str, Any]]] = [("measure the sample", {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}})]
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
        return self._proposal("pour is not planned yet", action("finish", report="pour task: not supported by this planner version"), ctx, {})


def _raw_titration_points(history: list[dict[str, Any]]) -> list[tuple[float, float]]:
    """(cumulative signed grams: acid negative, measured pH) from raw action/feedback pairs."""
    points: list[tuple[float, float]] = []
    cum, reagent = 0.0, None
    for h in history:
        act, fb = h.get("action", {}), h.get("feedback", {})
        if not h.get("ok"):
            continue
        if act.get("action") == "dispense":
            reagent = act["args"].get("reagent")
        elif act.get("action") == "pour":
            sign = -1.0 if reagent == "HCl" else 1.0
            cum += sign * float(act["args"].get("mass_g", 0.0))
        elif act.get("action") == "measure" and fb.get("ph") is not None:
            points.append((cum, float(fb["ph"])))
    return points


def _latest_raw_reading(history: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The last measurement, if nothing was poured after it (raw history only)."""
    for h in reversed(history):
        if not h.get("ok"):
            continue
        name = h["action"].get("action")
        if name == "pour":
            return None
        if name == "measure" and h["feedback"].get("ph") is not None:
            return {"ph": h["feedback"]["ph"], "ec_us_cm": h["feedback"].get("ec_us_cm")}
    return None
