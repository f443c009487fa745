"""Replaying a pH/EC trial through the agent's sample model: what its doses say about the lab.

The Strategist's facts of a titration: the sample model refitted to the trial's readings in the
order it took them (``replay_titration``), how far each reagent moved the pH, and the first
acid or base dose with the error its reading showed and the strength it assumed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from agents.chemistry_model import SampleModel
from agents.goals import Goal
from agents.state import Addition, LabState, Reading, doses

DEFAULT_LABELS = {"HCl": 0.1, "NaOH": 0.1, "KCl": 1.0}
ACID_BASE = ("HCl", "NaOH")
#: Bounds of the strength fit (agents.chemistry_model.SampleModel.fit_strength); a fit at a bound
#: says the model does not explain the trial.
K_BOUNDS = (0.2, 5.0)
#: The planner's dose clamps (agents.policies.planner.titration); a clamped first dose says
#: nothing about the strength it assumed.
DOSE_CLAMP_G = (0.01, 10.0)
#: Below this much delivered reagent, or this much pH movement, a dose carries no information.
MIN_INFORMATIVE_G = 0.02
MIN_INFORMATIVE_PH = 0.08


@dataclass
class Titration:
    """What a pH/EC trajectory measured, and the sample model refitted from it."""

    readings: list[Reading]
    additions: list[Addition]
    labels: dict[str, float]
    model: SampleModel
    informative: dict[str, bool] = field(default_factory=dict)
    residual_ph: float | None = None

    @property
    def first(self) -> Reading:
        return self.readings[0]

    @property
    def final(self) -> Reading | None:
        last = self.readings[-1]
        return last if last.is_current(len(self.additions)) else None

    def doses(self, n: int | None = None) -> dict[str, float]:
        """Cumulative grams per reagent after the first ``n`` additions (all by default)."""
        return doses(self.additions[: len(self.additions) if n is None else n])

    def moved(self, reagent: str) -> float:
        """Total pH movement (units) of the readings right after additions of ``reagent``."""
        total, prev = 0.0, self.readings[0]
        for r in self.readings[1:]:
            n = r.after_additions
            if n and n != prev.after_additions and self.additions[n - 1].reagent == reagent:
                total += abs(float(r.ph) - float(prev.ph))
            prev = r
        return total


def replay_titration(state: LabState, goal: Goal, labels: dict[str, float]) -> Titration | None:
    """Refit the planner's sample model to a trial's readings, in the order it took them.

    The buffer comes from the first reading; after each addition, the strength of the reagent
    just added is fitted to the reading that followed (EC for KCl), as the planner does online.
    Returns None when there is nothing to fit (no reading, or no addition).
    """
    readings = [r for r in state.readings if r.ph is not None]
    # Water a recovery added (to dilute, to immerse the probe) stays in: it is part of the
    # volume, and readings count every addition before them.
    additions = [a for a in state.additions if a.reagent in (*ACID_BASE, "KCl", "water")]
    if not readings or not any(a.reagent != "water" for a in additions) or readings[0].after_additions != 0:
        return None
    model = SampleModel(water_g=goal.sample_ml)
    model.fit_buffer(float(readings[0].ph), float(readings[0].ec_us_cm or 100.0))
    t = Titration(readings, additions, labels, model)
    moved = _refit_in_order(t)
    for reagent, grams in t.doses().items():
        if reagent == "water":
            continue
        k = model.k.get(reagent, 1.0)
        t.informative[reagent] = (
            grams >= MIN_INFORMATIVE_G
            and moved.get(reagent, 0.0) >= MIN_INFORMATIVE_PH
            and K_BOUNDS[0] * 1.05 < k < K_BOUNDS[1] * 0.95
        )
    # How well the final strengths explain every reading (pH units).
    errs = [abs(model.predict_ph(t.doses(r.after_additions), labels) - float(r.ph)) for r in readings[1:] if r.after_additions]
    t.residual_ph = round(max(errs), 3) if errs else None
    return t


def _refit_in_order(t: Titration) -> dict[str, float]:
    """Fit each reagent's strength to the reading after its addition; returns what each moved."""
    moved: dict[str, float] = {}
    prev = t.readings[0]
    for r in t.readings[1:]:
        n = r.after_additions
        if n == 0 or n == prev.after_additions:
            prev = r
            continue
        last = t.additions[n - 1].reagent
        if last in ACID_BASE:
            t.model.fit_strength(last, t.doses(n), float(r.ph), t.labels)
            moved[last] = moved.get(last, 0.0) + abs(float(r.ph) - float(prev.ph))
        elif last == "KCl" and r.ec_us_cm is not None:
            t.model.fit_ec_strength("KCl", t.doses(n), float(r.ec_us_cm), t.labels)
            moved["KCl"] = moved.get("KCl", 0.0) + 1.0
        prev = r
    return moved


def first_dose(t: Titration, goal: Goal) -> dict[str, Any] | None:
    """The first acid or base addition: its index, reagent, the error its reading showed and
    (``assumed_k``) the strength it assumed.

    The planner doses to the target with its current strength estimate, and a planner with
    experience raises its request by the pour loss it expects so that the right amount
    arrives: what *arrived* says which strength it believed (unless the dose was clamped).
    """
    # The first acid or base dose (a pH+EC trial may add salt first).
    i = next((n for n, a in enumerate(t.additions) if a.reagent in ACID_BASE), None)
    if i is None or goal.target_ph is None:
        return None
    first = t.additions[i]
    after = next((r for r in t.readings if r.after_additions == i + 1), None)
    if after is None:
        return None
    out: dict[str, Any] = {"index": i, "reagent": first.reagent, "error_ph": round(float(after.ph) - goal.target_ph, 3)}
    requested = float(first.requested_g or first.mass_g)
    if DOSE_CLAMP_G[0] < requested < DOSE_CLAMP_G[1]:
        m, before = t.model, t.doses(i)
        probe = SampleModel(water_g=m.water_g, phosphate_mol=m.phosphate_mol, basic_fraction=m.basic_fraction, fitted=True)
        k = probe.fit_strength(first.reagent, {**before, first.reagent: before.get(first.reagent, 0.0) + float(first.mass_g)}, goal.target_ph, t.labels)
        if K_BOUNDS[0] * 1.05 < k < K_BOUNDS[1] * 0.95:
            out["assumed_k"] = k
    return out


def strength_rtol(ph_moved: float) -> float:
    """How precisely a strength is known from a dose that moved the pH by ``ph_moved``.

    A reading is good to ~0.02 pH, so a 2-unit move pins k to a few per cent and a 0.2-unit move
    to ~25 %; the floor of 8 % is the model's own reproducibility (its buffer is a guess fitted to
    one reading: a base's strength fitted from different samples varies by ~3-5 %). The bank
    treats two strengths further apart than this as a contradiction.
    """
    return round(min(0.25, max(0.08, 0.04 + 0.04 / max(ph_moved, 0.1))), 3)


def pour_loss_g(additions: list[Addition], reagent: str) -> float:
    """Mean grams a pour of ``reagent`` fell short of its request (what stays wetting the tube)."""
    short = [float(a.requested_g) - float(a.mass_g) for a in additions if a.reagent == reagent and a.requested_g is not None]
    return round(sum(short) / len(short), 4) if short else 0.0


def first_pour_loss_g(additions: list[Addition], reagent: str) -> float | None:
    """Grams the trial's first pour of ``reagent`` fell short of its request: a pour from a dry
    tube leaves its whole wetting film behind, later pours mostly reuse it (None: no pour)."""
    first = next((a for a in additions if a.reagent == reagent and a.requested_g is not None), None)
    return None if first is None else round(float(first.requested_g) - float(first.mass_g), 4)
