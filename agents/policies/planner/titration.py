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


def measure_skill(target: str = "beaker") -> dict[str, Any]:
    """The semantic skill that stirs, rinses and measures pH and EC (a fresh dict each time)."""
    return {"action": "measure_solution", "args": {"target": target, "quantities": ["ph", "ec"]}}


def reagent_additions(state: Any) -> int:
    """Additions of a reagent (water a recovery added to dilute or to fill is none)."""
    return sum(1 for a in state.additions if a.reagent != "water")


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
        sample = ctx.state.sample_vessel()
        if reading is None:
            self._enqueue("measure the sample", measure_skill(sample), ctx)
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
            grams, stop = self._screen_dose(ctx, reagent, grams, TUBE_MIN_DOSE_G)
            if stop is not None:
                return self._proposal(*stop[:2], ctx, {**why, **stop[2]})
            why["dose_g"] = round(grams, 3)
            joint = self._joint_doses(ctx, reagent, grams, why)
            if joint is not None:
                return joint
        if self.method.structured_state:
            if self.method.experience:
                self._veto_limits(ctx)
            grams = self._capped(reagent, grams)
        if self.method.structured_state and grams < TUBE_MIN_DOSE_G:
            small = self._below_tube_minimum(ctx, ph, ec, reagent, grams, why)
            if small is not None:
                return small
            grams = TUBE_MIN_DOSE_G
        grams = round(min(max(grams, MIN_DOSE_G), MAX_DOSE_G), 3)
        self._enqueue(f"add {grams:.3f} g {reagent}", {"action": "add_reagent", "args": {"reagent": reagent, "mass_g": grams, "target": sample}}, ctx)
        self._enqueue(MEASURE_AFTER, measure_skill(sample), ctx)
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, why)

    def _below_tube_minimum(self, ctx: OperatorContext, ph: float, ec: float | None, reagent: str, grams: float, why: dict[str, Any]) -> Proposal | None:
        """The model asks for less than a tube pours: the smallest pour it can deliver, if the
        model says that lands within the tolerance and nearer the target than the reading is;
        else stop where the reading is if that is within the tolerance already (no deliverable
        dose gets closer); else None (dose the minimum and re-measure).

        Nearer, not only within: near pH 5 the phosphate buffer is spent and the smallest pour
        moves the pH by ~0.35, so from 5.16 it lands at 4.82 (the model said so, and the lab
        did): inside the tolerance, farther out, and one more dose to come back."""
        why["below_tube_minimum_g"] = round(grams, 4)
        dosed = doses(ctx.state.additions)
        labels = self._label_molar(ctx)
        ph_after, ec_after = self.model.predict({**dosed, reagent: dosed.get(reagent, 0.0) + TUBE_MIN_DOSE_G}, labels)
        why["minimum_dose_predicts"] = {"ph": round(ph_after, 2), "ec_us_cm": round(ec_after, 1)}
        after, now = self._off_target(ph_after, ec_after), self._off_target(ph, ec)
        if after <= 1.0 and after < now:
            return None
        if now <= 1.0:
            n_add = len(ctx.state.additions)
            report = f"pH {ph:.2f}" + (f", EC {ec:.0f} uS/cm" if ec is not None else "") + f" after {n_add} additions (the next dose, {grams:.3f} g {reagent}, is below what a tube pours)"
            return self._proposal("report the result", action("finish", report=report), ctx, {**why, "done": True})
        return None

    def _off_target(self, ph: float, ec: float | None) -> float:
        """How far a reading is from the goal in tolerances: the worse of pH and (phec) EC;
        1.0 is the tolerance's edge."""
        goal = self.goal
        off = abs(ph - goal.target_ph) / goal.ph_tolerance
        if goal.task == "phec":
            off = max(off, float("inf") if ec is None else abs(ec - goal.target_ec_us_cm) / goal.ec_tolerance_us_cm)
        return off

    def _titration_done(self, ctx: OperatorContext, ph: float, ec: float | None) -> Proposal | None:
        """The ``finish`` proposal when the target is reached or no more dosing helps, else None."""
        goal = self.goal
        ph_ok = abs(ph - goal.target_ph) <= goal.ph_tolerance * 0.75
        ec_ok = goal.task != "phec" or (ec is not None and abs(ec - goal.target_ec_us_cm) <= goal.ec_tolerance_us_cm * 0.75)
        # EC only goes up with what the shelf offers (salt, acid, base): past it, stop honestly.
        ec_past = goal.task == "phec" and ec is not None and ec > goal.target_ec_us_cm + goal.ec_tolerance_us_cm
        n_add = reagent_additions(ctx.state) if self.method.structured_state else sum(1 for h in ctx.history if h.get("ok") and h["action"].get("action") == "pour")
        lost = pours_that_did_not_arrive(ctx.state.pours) if self.method.structured_state else 0
        if ph_ok and ec_past and self.method.structured_state and self.method.replans and n_add < MAX_ADDITIONS and lost < MAX_LOST_POURS:
            diluted = self._dilute(ctx, float(ec))
            if diluted is not None:
                return diluted
        if not ((ph_ok and ec_ok) or n_add >= MAX_ADDITIONS or (ph_ok and ec_past) or lost >= MAX_LOST_POURS):
            return None
        report = f"pH {ph:.2f}" + (f", EC {ec:.0f} uS/cm" if ec is not None else "") + f" after {n_add} additions"
        if ph_ok and ec_past and not ec_ok:
            report += "; EC is above its target, and water would take the sample past 90 % of its beaker (nothing else on the shelf lowers it)"
        if lost >= MAX_LOST_POURS:
            report += f"; stopped: the last {lost} pours delivered nothing (by the balance)"
        return self._proposal("report the result", action("finish", report=report), ctx, {"ph": ph, "ec": ec, "done": ph_ok and ec_ok})

    def _dilute(self, ctx: OperatorContext, ec: float) -> Proposal | None:
        """EC above its target (a salt stronger than its label): water brings it down. The
        grams of water that take the EC to its target, EC being about inversely proportional to
        the volume; None when that would fill the beaker past 90 % or there is no water here."""
        goal, vessel = self.goal, ctx.state.sample_vessel()
        item, obj = ctx.inventory.get(vessel, {}), ctx.state.obj(vessel)
        if obj is None or not item.get("capacity_ml") or not any(v.get("reagent") == "water" and v.get("kind") == "station" for v in ctx.inventory.values()):
            return None
        volume = float(obj.liquid_mass_g or goal.sample_ml)
        water = volume * (ec / float(goal.target_ec_us_cm) - 1.0)
        if water < TUBE_MIN_DOSE_G or volume + water > 0.9 * float(item["capacity_ml"]):
            return None
        grams = round(min(water, 12.0), 3)  # what one tube carries; the reading after says what is left
        self._enqueue(f"recover ec.above_target by dilute: add {grams:.2f} g water (EC {ec:.0f} uS/cm, target {goal.target_ec_us_cm:.0f})",
                      {"action": "add_reagent", "args": {"reagent": "water", "mass_g": grams, "target": vessel}}, ctx)
        self._enqueue(MEASURE_AFTER, measure_skill(vessel), ctx)
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, {"ec": ec, "dilute_g": grams})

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
        seeded = getattr(getattr(self, "_xp", None), "seeded", {})
        knows_strength = reagent in seeded or reagent in {a.reagent for a in ctx.state.additions}
        if not knows_strength:
            grams *= FIRST_DOSE_HEDGE
            why["hedged"] = FIRST_DOSE_HEDGE
        why["dose_for"] = "ph"
        return reagent, grams, why

    def _joint_doses(self, ctx: OperatorContext, reagent: str, grams: float, why: dict[str, Any]) -> Proposal | None:
        """pH and EC in one go, when experience gives both reagents' effects (LabEvolver, phec).

        Before the first addition, with this lab's remembered strength of the pH reagent and of
        the salt, the sample model predicts both readings for any pair of doses: solve for the
        acid or base dose that reaches the pH with the salt in, and the salt dose that reaches
        the EC with the acid or base in (each refined once against the other), add both, then
        measure once. A reading that misses goes on step by step as usual. Never below what a
        tube pours: a salt dose smaller than that is left out.
        """
        goal = self.goal
        if goal.task != "phec" or not self.method.experience or ctx.state.additions or getattr(self, "_xp", None) is None:
            return None
        if why.get("dose_for") != "ph" or reagent not in self._xp.seeded or "KCl" not in self._xp.seeded or grams < TUBE_MIN_DOSE_G:
            return None
        labels = self._label_molar(ctx)
        if "KCl" not in labels:
            return None
        salt = self.model.dose_for_ec("KCl", goal.target_ec_us_cm, {reagent: grams}, labels)
        if salt >= TUBE_MIN_DOSE_G:
            grams = self.model.dose_for(reagent, goal.target_ph, {"KCl": salt}, labels)
            salt = self.model.dose_for_ec("KCl", goal.target_ec_us_cm, {reagent: grams}, labels)
        plan = [(reagent, round(min(grams, MAX_DOSE_G), 3))]
        if salt >= TUBE_MIN_DOSE_G:
            plan.append(("KCl", round(min(salt, MAX_DOSE_G), 3)))
        # A dose a recorded rule would cut is no joint plan: step by step instead.
        if any(self._screen_dose(ctx, r, g, TUBE_MIN_DOSE_G) != (g, None) for r, g in plan):
            return None
        ph_after, ec_after = self.model.predict(dict(plan), labels)
        self.used.extend(self._xp.pending.pop("KCl", []))
        for r, g in plan:
            self._enqueue(f"add {g:.3f} g {r}", {"action": "add_reagent", "args": {"reagent": r, "mass_g": g, "target": ctx.state.sample_vessel()}}, ctx)
        self._enqueue(MEASURE_AFTER, measure_skill(ctx.state.sample_vessel()), ctx)
        intent, act = self.queue.popleft()
        return self._proposal(intent, act, ctx, {**why, "joint": {r: g for r, g in plan}, "predicted": {"ph": round(ph_after, 2), "ec_us_cm": round(ec_after, 1)}})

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
