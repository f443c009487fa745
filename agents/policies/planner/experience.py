"""How the planner uses retrieved experience (labevolver only).

- First dose of the trial: the effective strength ``k`` of each reagent from this lab's skill
  records (stale ones superseded, conflicts resolved towards the best supported), refined for
  the reagent about to be dosed by dose–response pairs from a similar starting state (strategy
  records), and raised by the pour loss skill records remember.
- After the first remembered-strength dose: check the reading against what the strength
  predicted; a miss means the experience is stale (a new bottle).
- Safety records are the business of ``precheck`` (any action, any rule code).

``ExperienceSteps`` is the planner's part that does this (a mixin of ``PlannerPolicy``: it
reads the policy's goal, sample model, plan queue and the ids it reports as used).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from agents.chemistry_model import SampleModel
from agents.policies.operator import OperatorContext, RetrievedExperience
from agents.skills.labskill import action
from agents.state import doses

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
class ExperienceUse:
    """What the planner took from experience in this trial."""

    seeded: dict[str, dict[str, Any]] = field(default_factory=dict)
    pending: dict[str, list[str]] = field(default_factory=dict)  # reagent -> ids to credit at its dose
    checked: bool = False
    stale: dict[str, Any] | None = None


class ExperienceSteps:
    """The planner's use of experience; mixed into ``PlannerPolicy``."""

    def _apply_experience(self, ctx: OperatorContext) -> None:
        """Use the retrieved experience before each dose (see the module docstring).

        A record is reported as used only once the dose it informs is proposed.
        """
        if not self.experience_applied:
            self.experience_applied = True
            self._xp = ExperienceUse()
            if ctx.experience:
                self._seed_strengths(ctx)
        else:
            self._check_remembered_dose(ctx)
        reagent = self._next_reagent(ctx)
        self.used.extend(self._xp.pending.pop(reagent, []))

    def _probe_model(self) -> SampleModel:
        """A copy of the sample model to fit on without touching the planner's own."""
        m = self.model
        return SampleModel(water_g=m.water_g, phosphate_mol=m.phosphate_mol, basic_fraction=m.basic_fraction, fitted=m.fitted, k=dict(m.k))

    def _seed_strengths(self, ctx: OperatorContext) -> None:
        labels = self._label_molar(ctx)
        first = ctx.state.readings[0]
        if not self.model.fitted:
            self.model.fit_buffer(float(first.ph), float(first.ec_us_cm or 100.0))
        records = [e for e in ctx.experience if e.kind in ("skill", "strategy")]
        # Retrieval ranks this lab's records first (lab_id is a state feature); a record from
        # another lab may still fill the top K, and its bottles are not ours.
        lab = next((e.condition.get("lab_id") for e in records), None)
        records = [e for e in records if e.condition.get("lab_id") == lab]
        first_reagent = self._next_reagent(ctx)
        for reagent in list(self.model.k):
            skills = [e for e in records if e.kind == "skill" and e.payload.get("reagent") == reagent and "k" in e.payload]
            k, ids, why = resolve_strength(skills)
            if reagent == first_reagent and reagent in ("HCl", "NaOH"):
                k, ids, why = self._pair_dose_response(ctx, reagent, [e for e in records if e.kind == "strategy"], labels, k, ids, why)
            if k is None:
                continue
            self._xp.seeded[reagent] = {"k": k, "ids": ids, "why": why}
            self._xp.pending[reagent] = ids
            self.model.k[reagent] = k
            if reagent == first_reagent:
                self.model.k[reagent] = self._compensate_pour_loss(reagent, k, skills, labels)

    def _pair_dose_response(self, ctx: OperatorContext, reagent: str, strategies: list[RetrievedExperience], labels: dict[str, float],
                            k_skill: float | None, ids: list[str], why: str) -> tuple[float | None, list[str], str]:
        """Refine ``k`` with dose–response pairs from a similar starting state.

        A pair says "from pH0 (EC0), ``dose_g`` reached the target". Under this trial's own
        buffer fit, the strength that makes the remembered dose reach the remembered target
        carries what the lab-wide strength misses for this kind of sample. Only pairs whose
        start and target are close count (weight falls off within ~0.15 pH), and only pairs
        consistent with the skill strength (a pair from before a new bottle is ignored).
        """
        num = den = 0.0
        pair_ids = []
        for e in strategies:
            k_pair, w = self._pair_strength(ctx, reagent, e, labels)
            if k_pair is None or (k_skill is not None and abs(k_pair - k_skill) / k_skill > PAIR_CONSISTENT_RTOL):
                continue
            w *= max(float(e.record_score), 0.1)
            num += w * k_pair
            den += w
            pair_ids.append(e.id)
        if den == 0:
            return k_skill, ids, why
        k_pairs = num / den
        if k_skill is None:
            return k_pairs, pair_ids, f"{len(pair_ids)} dose-response pair(s) from a similar start"
        # The lab-wide strength counts as one pair of full weight.
        k = (k_skill + den * k_pairs) / (1.0 + den)
        return k, ids + pair_ids, why + f"; refined by {len(pair_ids)} dose-response pair(s) from a similar start"

    def _pair_strength(self, ctx: OperatorContext, reagent: str, e: RetrievedExperience, labels: dict[str, float]) -> tuple[float | None, float]:
        """(strength a strategy record implies, its similarity weight); None if it does not apply."""
        first = ctx.state.readings[0]
        ph0, ec0 = float(first.ph), first.ec_us_cm
        p, c = e.payload, e.condition
        if p.get("reagent") != reagent or not p.get("dose_g") or c.get("initial_ph") is None or c.get("target_ph") is None:
            return None, 0.0
        w = math.exp(-0.5 * ((float(c["initial_ph"]) - ph0) / 0.15) ** 2) * math.exp(-0.5 * ((float(c["target_ph"]) - self.goal.target_ph) / 0.1) ** 2)
        if ec0 is not None and c.get("initial_ec_us_cm") is not None:
            w *= math.exp(-0.5 * ((float(c["initial_ec_us_cm"]) - float(ec0)) / 30.0) ** 2)
        if w < 0.5:
            return None, 0.0
        k_pair = self._probe_model().fit_strength(reagent, {reagent: float(p["dose_g"])}, float(c["target_ph"]), labels)
        if not 0.25 < k_pair < 4.5:
            return None, 0.0
        return k_pair, w

    def _compensate_pour_loss(self, reagent: str, k: float, skills: list[RetrievedExperience], labels: dict[str, float]) -> float:
        """The strength to dose the first addition with, so that what *arrives* is right.

        Skill records say how much a pour of this reagent fell short of its request
        (``_first_pour_loss_g``, else ``_pour_loss_g``: what stays wetting the tube). The planner requests what its model
        says must arrive, so the first request is scaled up by that loss, through ``k``
        (``_model_dose`` computes the grams; later doses are refitted on delivered masses).
        """
        # The first dose pours from a dry tube, which keeps its whole wetting film: the loss of
        # a trial's first pour when the records have it, else the mean loss of any pour.
        key = "_first_pour_loss_g" if any(isinstance(e.payload.get("_first_pour_loss_g"), (int, float)) for e in skills) else "_pour_loss_g"
        losses = [(max(float(e.record_score), 0.05), float(e.payload[key])) for e in skills if isinstance(e.payload.get(key), (int, float))]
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
        first = next((i for i, a in enumerate(adds) if a.reagent in ("HCl", "NaOH")), None)
        if xp.checked or first is None:
            return
        reagent = adds[first].reagent
        reading = ctx.state.current_reading()
        if reading is not None and reading.ph is None:
            reading = None
        if reagent not in xp.seeded or reading is None or len(adds) != first + 1:
            xp.checked = reading is not None
            return
        xp.checked = True
        labels, dosed = self._label_molar(ctx), doses(adds)
        probe = self._probe_model()
        probe.k[reagent] = xp.seeded[reagent]["k"]  # the remembered strength, without the pour-loss allowance
        predicted, observed = probe.predict_ph(dosed, labels), float(reading.ph)
        if abs(observed - predicted) <= max(STALE_MISS_PH, self.goal.ph_tolerance / 2):
            return
        k_seed = xp.seeded[reagent]["k"]
        k_obs = self._probe_model().fit_strength(reagent, dosed, observed, labels)
        if abs(k_obs - k_seed) / k_seed <= STALE_K_RTOL:
            return
        xp.stale = {"reagent": reagent, "k_remembered": round(k_seed, 4), "k_measured": round(k_obs, 4), "ids": list(xp.seeded[reagent]["ids"])}
        text = (f"First dose missed: {reagent} predicted pH {predicted:.2f}, measured {observed:.2f}. The remembered strength "
                f"k = {k_seed:.3f} looks stale (this dose says {k_obs:.3f}; a new bottle?); refitting from measurements. "
                f"Experience: {', '.join(xp.stale['ids'])}")
        self.queue.append(("note: the remembered reagent strength looks stale", action("note", text=text[:1000])))


def resolve_strength(records: list[RetrievedExperience]) -> tuple[float | None, list[str], str]:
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
    superseded = _superseded(records)
    live = [e for e in records if all(e is not b for b in superseded)] or list(records)
    if len(live) == len(records):
        superseded = []
    groups: list[list[RetrievedExperience]] = []
    for e in sorted(live, key=lambda e: -float(e.record_score)):
        k = float(e.payload["k"])
        for g in groups:
            k0 = float(g[0].payload["k"])
            if abs(k - k0) <= min(_rtol(e), _rtol(g[0])) * k0:
                g.append(e)
                break
        else:
            groups.append([e])
    ids = [e.id for e in live] + [e.id for e in superseded]
    why = f"k from {len(live)} skill record(s)"
    if superseded:
        why += f"; {len(superseded)} superseded after a new bottle"
    if len(groups) == 1:
        return _mean_k(groups[0]), ids, why
    best = max(groups, key=lambda g: sum(max(float(e.record_score), 0.05) / _rtol(e) for e in g))
    return _mean_k(best), ids, why + f"; {len(groups)} disagreeing groups: the best supported taken"


def _rtol(e: RetrievedExperience) -> float:
    v = e.payload.get("_rtol")
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else K_AGREE_RTOL


def _superseded(records: list[RetrievedExperience]) -> list[RetrievedExperience]:
    """Records from an old bottle: a later record replaced their strength (``_replaces_k``).

    Two records that each claim to replace the other (a bottle came back to an old strength,
    and the old record was confirmed again): the later claim holds; without dates, neither.
    """

    def replaces(a: RetrievedExperience, b: RetrievedExperience) -> bool:
        old_k, kb = a.payload.get("_replaces_k"), float(b.payload["k"])
        return (a is not b and isinstance(old_k, (int, float)) and abs(kb - float(old_k)) <= _rtol(b) * kb
                and abs(kb - float(a.payload["k"])) > _rtol(a) * kb)

    def later(a: RetrievedExperience, b: RetrievedExperience) -> bool:
        ta, tb = a.payload.get("_noted_at"), b.payload.get("_noted_at")
        return isinstance(ta, (int, float)) and isinstance(tb, (int, float)) and ta > tb

    return [b for b in records if any(replaces(a, b) and (not replaces(b, a) or later(a, b)) for a in records)]


def _mean_k(group: list[RetrievedExperience]) -> float:
    w = [max(float(e.record_score), 0.05) for e in group]
    return sum(wi * float(e.payload["k"]) for wi, e in zip(w, group)) / sum(w)
