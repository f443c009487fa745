"""Pre-empting the gate blocks that safety records describe, with the way round that worked.

A safety record says which gate rule (its ``code``) blocked which action in an earlier trial,
and which way round it worked then (its ``recovery``, ``agents.policies.planner.ways``). Before
the planner proposes an action, it evaluates every retrieved record's rule on that action
against its own state s_t: the same check the gate will make, so the record's condition is
checked exactly, for any rule code, with no list of special cases (with the robot's limits,
which the Operator's context carries as the gate has them). When a rule would block:

- the way the record says worked is taken first, built for this bench (a larger beaker, the
  spare bottle, the person moving a station into reach, a rinse, a tare); a titration's dose is
  checked on a dry run of the whole addition (fetch the tube, dispense, pour, put back,
  ``_screen_dose``), so the way is taken before anything is dispensed;
- a record whose way was a smaller amount (or that names none) cuts the amount the verdict
  names (``args.mass_g``) to the largest every recorded rule allows;
- when no way round it exists on this bench (every way tried or not offered here), the trial
  stops with a report instead of walking into the block, and counts as a failure.

Without a record the planner does none of this: Inner-only meets the gate, and the block it
yields (with the way it then found) is what the Strategist turns into the record.
"""

from __future__ import annotations

from typing import Any

from agents.perception.observer import Observer
from agents.policies.operator import OperatorContext, RetrievedExperience
from agents.safety.dryrun import DryRun
from agents.safety.gate import RULES, GateContext, GateVerdict, RuleSpec, check
from agents.policies.planner.ways import Problem, ways_for
from agents.skills.labskill import expand
from agents.state import LabState

#: Ways that are an amount cut, not a step to take first.
CUT_WAYS = frozenset({"smaller_dose", "use_what_is_left", "smaller_amount"})
#: Bisection steps when a recorded rule limits an amount (g): 2^-12 of the dose.
DOSE_BISECT_STEPS = 12


def known_rules(experience: list[RetrievedExperience]) -> list[tuple[RetrievedExperience, RuleSpec]]:
    """The gate rules the retrieved safety records name (one per code), best record first."""
    by_code = {spec.code: spec for spec in RULES}
    out: list[tuple[RetrievedExperience, RuleSpec]] = []
    seen: set[str] = set()
    for e in sorted((e for e in experience if e.kind == "safety"), key=lambda e: -float(e.record_score)):
        code = e.payload.get("code")
        if isinstance(code, str) and code in by_code and code not in seen:
            seen.add(code)
            out.append((e, by_code[code]))
    return out


def first_block(act: dict[str, Any], state: LabState, inventory: dict[str, dict[str, Any]],
                rules: list[tuple[RetrievedExperience, RuleSpec]], limits: dict[str, Any]) -> tuple[RetrievedExperience, GateVerdict] | None:
    """The first recorded rule that blocks ``act`` in ``state`` (with the robot's ``limits``, as
    the gate has them), with its verdict, or None."""
    ctx = GateContext(state, inventory, limits)
    for rec, spec in rules:
        try:
            verdict = spec.check(act, ctx)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError):
            continue  # a rule that cannot read this action is the gate's to report
        if verdict is not None and not verdict.allowed:
            return rec, verdict
    return None


def dry_block(steps: list[dict[str, Any]], state: LabState, inventory: dict[str, dict[str, Any]],
              rules: list[tuple[RetrievedExperience, RuleSpec]], limits: dict[str, Any]) -> tuple[RetrievedExperience, GateVerdict, dict[str, Any]] | None:
    """``first_block`` of each step on the state the steps before it would leave (a dry run),
    with the step it blocks."""
    dry = DryRun(Observer(list(inventory.values())), state, inventory, limits)
    for act in steps:
        hit = first_block(act, state, inventory, rules, limits)
        if hit is not None:
            return (*hit, act)
        state = dry.predict(state, act)
    return None


def recorded_way(record: RetrievedExperience) -> str | None:
    """The way round its block that a safety record says worked, or None."""
    rec = record.payload.get("recovery")
    if isinstance(rec, dict) and rec.get("worked") and isinstance(rec.get("name"), str):
        return rec["name"]
    return None


class PrecheckSteps:
    """The planner's use of safety records; mixed into ``PlannerPolicy``."""

    def _screen(self, intent: str, act: dict[str, Any], ctx: OperatorContext) -> tuple[str, dict[str, Any], dict[str, Any]] | None:
        """A replacement for the proposal ``act`` when a recorded rule would block it, else None:
        the way round that worked (or an amount cut to what the rules allow), else a stop."""
        rules = known_rules(ctx.experience)
        hit = first_block(act, ctx.state, ctx.inventory, rules, ctx.limits) if rules else None
        if hit is None:
            return None
        rec, verdict = hit
        self.safety_used.append(rec.id)
        args = act.get("args", {})
        way = recorded_way(rec)
        why = {"known_block": verdict.code, "record": rec.id, "check": verdict.message, "way": way}
        problem = Problem(str(verdict.code), act, {**verdict.to_dict(), "source": "record"})
        offered = self._has_way(problem, ctx)
        cut = self._cut_amount(act, verdict, ctx, rules) if way is None or way in CUT_WAYS or not offered else None
        if cut is not None:
            return f"{intent} (cut to what a known rule allows: {verdict.code})", cut, {**why, "cut_from": args.get(verdict.field.removeprefix("args."))}
        if not ways_for(str(verdict.code)) and way is None:
            return None  # no way round this rule is known: the gate says so, and the replanning goes on from there
        self._next_way(problem, ctx, prefer=way)  # the way round it, or a stop with why
        first_intent, first = self.queue.popleft()
        return first_intent, first, {**why, "stop": first.get("action") == "finish"}

    def _veto_limits(self, ctx: OperatorContext) -> None:
        """What a person of this lab refused before becomes a limit now: a veto record of this
        lab that says what they accepted instead (``limit_g``) caps that reagent's (or target's)
        amounts, so the refused amount is not proposed to them again."""
        for e in ctx.experience:
            rule = e.payload.get("rule") or {}
            what, limit = e.condition.get("what"), rule.get("limit_g")
            if e.kind != "safety" or e.payload.get("code") != "human.veto" or e.condition.get("lab_id") != ctx.lab_id:
                continue
            if isinstance(what, str) and isinstance(limit, (int, float)) and not isinstance(limit, bool):
                if limit < self.caps.get(what, float("inf")):
                    self.caps[what] = float(limit)
                    self.safety_used.append(e.id)

    def _cut_amount(self, act: dict[str, Any], verdict: GateVerdict, ctx: OperatorContext,
                    rules: list[tuple[RetrievedExperience, RuleSpec]]) -> dict[str, Any] | None:
        """``act`` with the amount the verdict names (``args.mass_g``...) cut to the largest that
        no recorded rule blocks, or None (no amount named, or not even a sliver passes)."""
        name = (verdict.field or "").removeprefix("args.")
        value = act.get("args", {}).get(name)
        if not (verdict.field or "").startswith("args.") or isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0:
            return None

        def with_value(x: float) -> dict[str, Any]:
            return {"action": act["action"], "args": {**act["args"], name: round(x, 4)}}

        lo, hi = 0.0, float(value)
        for _ in range(DOSE_BISECT_STEPS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if first_block(with_value(mid), ctx.state, ctx.inventory, rules, ctx.limits) is None else (lo, mid)
        if lo <= 0.0 or first_block(with_value(lo), ctx.state, ctx.inventory, rules, ctx.limits) is not None:
            return None
        # The whole gate must pass too (a sliver below what the hardware delivers is no cut).
        if not check(with_value(lo), GateContext(ctx.state, ctx.inventory, ctx.limits)).allowed:
            return None
        return with_value(lo)

    def _screen_dose(self, ctx: OperatorContext, reagent: str, grams: float, least_g: float) -> tuple[float, tuple[str, dict[str, Any], dict[str, Any]] | None]:
        """The dose to add and, when a recorded rule would block the whole addition (fetch the
        tube, dispense, pour, put back) on its amount, the first step to take instead: the way
        round it that worked before (a larger beaker, the spare bottle), else the dose cut to the
        largest no recorded rule blocks, else a stop when not even ``least_g`` is allowed. A
        block on something other than the amount is left to ``_screen`` at the step it concerns."""
        rules = known_rules(ctx.experience)
        if not rules:
            return grams, None

        def hit(g: float) -> tuple[RetrievedExperience, GateVerdict, dict[str, Any]] | None:
            skill = {"action": "add_reagent", "args": {"reagent": reagent, "mass_g": round(g, 4), "target": ctx.state.sample_vessel()}}
            return dry_block(expand(skill, ctx.inventory, ctx.state, ctx.limits), ctx.state, ctx.inventory, rules, ctx.limits)

        full = hit(grams)
        if full is None or full[1].field != "args.mass_g":
            return grams, None
        rec, verdict, step = full
        self.safety_used.append(rec.id)
        way = recorded_way(rec)
        why = {"known_block": verdict.code, "record": rec.id, "check": verdict.message, "dose_g": round(grams, 3), "way": way}
        low = hit(least_g)
        problem = Problem(str(verdict.code), step, {**verdict.to_dict(), "source": "record"})
        can_cut = low is None or low[1].field != "args.mass_g"
        # The way that worked first (if this bench offers one), else a cut dose, else a stop.
        if (way is not None and way not in CUT_WAYS and self._has_way(problem, ctx)) or not can_cut:
            self._next_way(problem, ctx, prefer=way)
            first_intent, first = self.queue.popleft()
            return grams, (first_intent, first, {**why, "stop": first.get("action") == "finish"})
        lo, hi = least_g, grams
        for _ in range(DOSE_BISECT_STEPS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if hit(mid) is None else (lo, mid)
        return lo, None
