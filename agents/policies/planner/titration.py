"""Titration (ph, phec): measure, dose from the sample model, re-measure, until the target.

``TitrationSteps`` is the planner's part for the titration tasks (a mixin of ``PlannerPolicy``).
Methods with structured state dose from the agent's PHREEQC sample model, refitted to every
reading; ReAct steps on the raw readings (``agents.policies.planner.react``).
"""

from __future__ import annotations

from typing import Any

from agents.policies.operator import OperatorContext, Proposal
from agents.policies.planner.react import latest_raw_reading, react_dose
from agents.skills.labskill import action
from agents.state import Reading, doses

MAX_ADDITIONS = 8
# Pours that delivered nothing (by the balance) in a row before the planner stops trying.
MAX_LOST_POURS = 3
MEASURE_AFTER = "measure after the addition"
MIN_DOSE_G = 0.01
#: The least the planner asks a 15 mL tube to pour: a dry tube holding less than ~0.15 g pours
#: nothing (capillarity), and what a used tube's wetting film (~0.02-0.07 g) adds makes 0.1 g
#: pour (the lab's pour skill; docs/simulator.md). 0.01 g requests delivered nothing.
TUBE_MIN_DOSE_G = 0.1
MAX_DOSE_G = 10.0
# Without experience the bottle's true strength is unknown (labels are off by up to ~20 %):
# aim a little short of the target on the first dose rather than overshoot and back-titrate.
FIRST_DOSE_HEDGE = 0.85


def measure_skill() -> dict[str, Any]:
    """The semantic skill that stirs, rinses and measures pH and EC (a fresh dict each time)."""
    return {"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}


def pours_that_did_not_arrive(pours: list[dict[str, Any]]) -> int:
    """How many of the last pours in a row delivered nothing (by the balance)."""
    n = 0
    for p in reversed(pours):
        if p.get("delivered_g", 0.0) >= 0.02:
            break
        n += 1
    return n


class TitrationSteps:
    """The planner's titration tasks; mixed into ``PlannerPolicy``."""

    def _latest_reading(self, ctx: OperatorContext) -> Reading | None:
        reading = ctx.state.current_reading()
        return reading if reading is not None and reading.ph is not None else None

    def _titrate(self, ctx: OperatorContext) -> Proposal:
        reading = self._latest_reading(ctx) if self.method.structured_state else latest_raw_reading(ctx.history)
        if reading is None:
            self._enqueue("measure the sample", measure_skill(), ctx)
            self._rinse_if_known_dirty(ctx)
            intent, act = self.queue.popleft()
            return self._proposal(intent, act, ctx, {"why": "no reading since the last addition"})
        ph, ec = float(reading.ph), reading.ec_us_cm
        done = self._titration_done(ctx, ph, ec)
        if done is not None:
            return done
        if self.method.structured_state:
            reagent, grams, why = self._model_dose(ctx, ph, ec)
        else:
            reagent, grams, why = react_dose(self.goal, ctx.history, ph, ec)
        if self.method.experience and self.method.structured_state:
            limited = self._known_dose_limit(ctx, reagent, grams, ph, ec, why)
            if isinstance(limited, Proposal):
                return limited
            grams = limited
        if self.method.structured_state and grams < TUBE_MIN_DOSE_G:
            small = self._below_tube_minimum(ctx, ph, ec, reagent, grams, why)
            if small is not None:
                return small
            grams = TUBE_MIN_DOSE_G
        grams = round(min(max(grams, MIN_DOSE_G), MAX_DOSE_G), 3)
        self._enqueue(f"add {grams:.3f} g {reagent}", {"action": "add_reagent", "args": {"reagent": reagent, "mass_g": grams, "target": "beaker"}}, ctx)
        self._enqueue(MEASURE_AFTER, measure_skill(), ctx)
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, why)

    def _safety_rules(self, ctx: OperatorContext, check: str) -> list[Any]:
        """Retrieved safety records whose rule checks ``check`` (what the gate taught)."""
        return [e for e in ctx.experience if e.kind == "safety" and isinstance(e.payload.get("rule"), dict) and e.payload["rule"].get("check") == check]

    def _rinse_if_known_dirty(self, ctx: OperatorContext) -> None:
        """A safety record says measuring with a dirty probe is blocked: if the probe is not
        clean now, rinse it right before the measurement (its remedy)."""
        rules = self._safety_rules(ctx, "probe_clean") if self.method.experience else []
        probe = ctx.state.obj("probe")
        if not rules or probe is None or probe.clean:
            return
        items = list(self.queue)
        at = next((i for i, (_, a) in enumerate(items) if a.get("action") == "measure"), None)
        if at is None:
            return
        items.insert(at, ("rinse the probe first: it is not clean (a known block)", action("rinse")))
        self.queue.clear()
        self.queue.extend(items)
        self.used.append(rules[0].id)

    def _known_dose_limit(self, ctx: OperatorContext, reagent: str, grams: float, ph: float, ec: float | None, why: dict[str, Any]) -> float | Proposal:
        """Safety records with ``check: dose_limit`` (too little left in the bottle, overflow):
        keep the dose within what the sheet says is left and within a remembered limit; when
        less is left than a tube pours, stop and say so instead of asking the gate."""
        rules = self._safety_rules(ctx, "dose_limit")
        if not rules:
            return grams
        left = None
        for item in ctx.inventory.values():
            if item.get("kind") == "station" and item.get("reagent") == reagent and isinstance(item.get("stock_ml"), (int, float)):
                left = float(item["stock_ml"]) - ctx.state.dispensed_g.get(reagent, 0.0)
        limits = [float(e.payload["rule"]["limit_g"]) for e in rules if isinstance(e.payload["rule"].get("limit_g"), (int, float)) and e.payload.get("action") in ("dispense", "pour", "add_reagent")]
        cap = min([grams, *limits, *([0.9 * left] if left is not None else [])])
        if cap >= grams:
            return grams
        self.used.append(rules[0].id)
        if left is not None and 0.9 * left < TUBE_MIN_DOSE_G:
            report = (f"pH {ph:.2f}" + (f", EC {ec:.0f} uS/cm" if ec is not None else "") + f" after {len(ctx.state.additions)} additions; "
                      f"stopped: only ~{max(left or 0.0, 0.0):.1f} mL of {reagent} left (a known block): refill the bottle")
            return self._proposal("report the result", action("finish", report=report), ctx, {**why, "dose_limit_g": round(cap, 3)})
        if cap < grams:
            why["dose_limit_g"] = round(cap, 3)
        return cap

    def _below_tube_minimum(self, ctx: OperatorContext, ph: float, ec: float | None, reagent: str, grams: float, why: dict[str, Any]) -> Proposal | None:
        """The model asks for less than a tube pours: the smallest pour it can deliver, if the
        model says that lands within the tolerance, else stop where the reading is if that is
        within the tolerance already (no deliverable dose gets closer); else None (dose the
        minimum and re-measure)."""
        goal = self.goal
        why["below_tube_minimum_g"] = round(grams, 4)
        dosed = doses(ctx.state.additions)
        labels = self._label_molar(ctx)
        ph_after, ec_after = self.model.predict({**dosed, reagent: dosed.get(reagent, 0.0) + TUBE_MIN_DOSE_G}, labels)
        lands = abs(ph_after - goal.target_ph) <= goal.ph_tolerance and (goal.task != "phec" or abs(ec_after - goal.target_ec_us_cm) <= goal.ec_tolerance_us_cm)
        if lands:
            return None
        ph_in = abs(ph - goal.target_ph) <= goal.ph_tolerance
        ec_in = goal.task != "phec" or (ec is not None and abs(ec - goal.target_ec_us_cm) <= goal.ec_tolerance_us_cm)
        if ph_in and ec_in:
            n_add = len(ctx.state.additions)
            report = f"pH {ph:.2f}" + (f", EC {ec:.0f} uS/cm" if ec is not None else "") + f" after {n_add} additions (the next dose, {grams:.3f} g {reagent}, is below what a tube pours)"
            return self._proposal("report the result", action("finish", report=report), ctx, {**why, "done": True})
        return None

    def _titration_done(self, ctx: OperatorContext, ph: float, ec: float | None) -> Proposal | None:
        """The ``finish`` proposal when the target is reached or no more dosing helps, else None."""
        goal = self.goal
        ph_ok = abs(ph - goal.target_ph) <= goal.ph_tolerance * 0.75
        ec_ok = goal.task != "phec" or (ec is not None and abs(ec - goal.target_ec_us_cm) <= goal.ec_tolerance_us_cm * 0.75)
        # EC only goes up with what the shelf offers (salt, acid, base): past it, stop honestly.
        ec_past = goal.task == "phec" and ec is not None and ec > goal.target_ec_us_cm + goal.ec_tolerance_us_cm
        n_add = len(ctx.state.additions) if self.method.structured_state else sum(1 for h in ctx.history if h.get("ok") and h["action"].get("action") == "pour")
        lost = pours_that_did_not_arrive(ctx.state.pours) if self.method.structured_state else 0
        if not ((ph_ok and ec_ok) or n_add >= MAX_ADDITIONS or (ph_ok and ec_past) or lost >= MAX_LOST_POURS):
            return None
        report = f"pH {ph:.2f}" + (f", EC {ec:.0f} uS/cm" if ec is not None else "") + f" after {n_add} additions"
        if ph_ok and ec_past and not ec_ok:
            report += "; EC is above its target and no reagent on the shelf lowers it"
        if lost >= MAX_LOST_POURS:
            report += f"; stopped: the last {lost} pours delivered nothing (by the balance)"
        return self._proposal("report the result", action("finish", report=report), ctx, {"ph": ph, "ec": ec, "done": ph_ok and ec_ok})

    def _model_dose(self, ctx: OperatorContext, ph: float, ec: float | None) -> tuple[str, float, dict[str, Any]]:
        goal, labels = self.goal, self._label_molar(ctx)
        dosed = doses(ctx.state.additions)
        if self.method.experience:
            self._apply_experience(ctx)
        self._refit(ctx, ph, ec, dosed, labels)
        why: dict[str, Any] = {"ph": ph, "ec": ec, "k": {r: round(v, 3) for r, v in self.model.k.items()}, "buffer_mol": self.model.phosphate_mol}
        # pH first: acid and base raise EC too, salt hardly moves pH, and nothing lowers EC.
        ph_ok = abs(ph - goal.target_ph) <= goal.ph_tolerance * 0.75
        if goal.task == "phec" and ph_ok and ec is not None and ec < goal.target_ec_us_cm - goal.ec_tolerance_us_cm * 0.75 and "KCl" in labels:
            grams = self.model.dose_for_ec("KCl", goal.target_ec_us_cm, dosed, labels)
            why["dose_for"] = "ec"
            return "KCl", grams, why
        reagent = "HCl" if ph > goal.target_ph else "NaOH"
        grams = self.model.dose_for(reagent, goal.target_ph, dosed, labels)
        knows_strength = any(u for u in self.used) or reagent in {a.reagent for a in ctx.state.additions}
        if not knows_strength:
            grams *= FIRST_DOSE_HEDGE
            why["hedged"] = FIRST_DOSE_HEDGE
        why["dose_for"] = "ph"
        return reagent, grams, why

    def _refit(self, ctx: OperatorContext, ph: float, ec: float | None, dosed: dict[str, float], labels: dict[str, float]) -> None:
        """Fit the buffer to the first reading, then the last reagent's strength to each new one."""
        n_add = len(ctx.state.additions)
        if not self.model.fitted:
            first = ctx.state.readings[0]
            self.model.fit_buffer(float(first.ph), float(first.ec_us_cm or 100.0))
        elif self.fitted_after != n_add and ctx.state.additions:
            last = ctx.state.additions[-1].reagent
            if last == "KCl" and ec is not None:
                self.model.fit_ec_strength("KCl", dosed, float(ec), labels)
            elif last in ("HCl", "NaOH"):
                self.model.fit_strength(last, dosed, ph, labels)
        self.fitted_after = n_add

    def _next_reagent(self, ctx: OperatorContext) -> str:
        """The reagent ``_model_dose`` is about to dose (same rule)."""
        goal = self.goal
        reading = self._latest_reading(ctx) or (ctx.state.readings[-1] if ctx.state.readings else None)
        ph, ec = (reading.ph, reading.ec_us_cm) if reading is not None else (None, None)
        ph_ok = ph is not None and abs(ph - goal.target_ph) <= goal.ph_tolerance * 0.75
        if goal.task == "phec" and ph_ok and ec is not None and ec < goal.target_ec_us_cm - goal.ec_tolerance_us_cm * 0.75 and "KCl" in self._label_molar(ctx):
            return "KCl"
        return "HCl" if ph is not None and ph > goal.target_ph else "NaOH"
