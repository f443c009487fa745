"""Pre-empting the gate blocks that safety records describe (LabEvolver only).

A safety record says which gate rule (its ``code``) blocked which action in an earlier trial, and
what the remedy was. Before the planner proposes an action, it evaluates every retrieved record's
rule on that action against its own state s_t: the same check the gate will make, so the
record's condition is checked exactly, for any rule code, with no list of special cases (with the
robot's limits, which the Operator's context carries as the gate has them). When a rule would
block:

- an amount (the verdict names ``args.mass_g``): at planning time the dose is cut to the largest
  amount every recorded rule allows on a dry run of the whole addition (``_screen_dose``), and at
  proposal time an action's amount to the largest the rule allows (a pour of the pour task);
  when nothing a tube can pour is allowed: stop and say why;
- a remedy that is an action the planner can take from s_t (``observe``, ``rinse``, ``place``;
  the record's, else the first such action the gate's remedy text names): take it first, then
  the action again; if the rule still blocks after the remedy, stop;
- anything else (no remedy the bench offers: ``replan``, a remedy in words): stop with a report
  of what the record and the check say, instead of walking into the block.

Without a record the planner does none of this: Inner-only meets the gate, and the block it
yields is what the Strategist turns into the record.
"""

from __future__ import annotations

import re
from typing import Any, Callable

from agents.perception.observer import Observer
from agents.policies.operator import OperatorContext, RetrievedExperience
from agents.safety.dryrun import DryRun
from agents.safety.gate import RULES, GateContext, GateVerdict, RuleSpec, check
from agents.skills.labskill import action, expand
from agents.state import LabState

#: Remedies the planner can take from its state, as atomic actions.
REMEDY_STEPS: dict[str, Callable[[LabState], list[dict[str, Any]]]] = {
    "observe": lambda state: [action("observe")],
    "rinse": lambda state: [action("rinse")] if state.A.holding == "probe" else [],
    "place": lambda state: [action("place", location="home")] if state.A.holding is not None else [],
}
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
              rules: list[tuple[RetrievedExperience, RuleSpec]], limits: dict[str, Any]) -> tuple[RetrievedExperience, GateVerdict] | None:
    """``first_block`` of each step on the state the steps before it would leave (a dry run)."""
    dry = DryRun(Observer(list(inventory.values())), state, inventory, limits)
    for act in steps:
        hit = first_block(act, state, inventory, rules, limits)
        if hit is not None:
            return hit
        state = dry.predict(state, act)
    return None


def remedy_steps(recorded: str, said: str, state: LabState) -> tuple[str, list[dict[str, Any]]]:
    """The remedy to take, as atomic steps: the record's, else the first remedy action the
    gate's own remedy text names ("... or observe first"); ("", []) when there is none here."""
    words = [recorded, *re.findall(r"[a-z_]+", (said or "").lower())]
    for word in words:
        if word in REMEDY_STEPS:
            steps = REMEDY_STEPS[word](state)
            if steps:
                return word, steps
    return recorded, []


class PrecheckSteps:
    """The planner's use of safety records; mixed into ``PlannerPolicy``."""

    def _screen(self, intent: str, act: dict[str, Any], ctx: OperatorContext) -> tuple[str, dict[str, Any], dict[str, Any]] | None:
        """A replacement for the proposal ``act`` when a recorded rule would block it, else None."""
        rules = known_rules(ctx.experience)
        hit = first_block(act, ctx.state, ctx.inventory, rules, ctx.limits) if rules else None
        if hit is None:
            return None
        rec, verdict = hit
        self.safety_used.append(rec.id)
        args = act.get("args", {})
        key = (verdict.code, act["action"], str(args.get("object") or args.get("target") or ""))
        remedy, steps = remedy_steps(str((rec.payload.get("rule") or {}).get("remedy") or ""), verdict.remedy, ctx.state)
        why = {"known_block": verdict.code, "record": rec.id, "check": verdict.message}
        cut = self._cut_amount(act, verdict, ctx, rules)
        if cut is not None:
            return f"{intent} (cut to what a known rule allows: {verdict.code})", cut, {**why, "cut_from": args.get(verdict.field.removeprefix("args."))}
        if steps and key not in self.remedied:
            self.remedied.add(key)
            again = {"action": act["action"], "args": {k: v for k, v in args.items() if not (act["action"] == "grasp" and k == "at")}}
            self.queue.appendleft((intent, again))  # the action again after the remedy (a grasp re-grounded)
            for step in reversed(steps[1:]):
                self.queue.appendleft((f"{remedy} first (a known block)", step))
            return f"{remedy} first: {verdict.message} (a known block, {verdict.code})", steps[0], {**why, "remedy": remedy}
        return self._stop_before(act, verdict, ctx, why)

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

    def _stop_before(self, act: dict[str, Any], verdict: GateVerdict, ctx: OperatorContext, why: dict[str, Any]) -> tuple[str, dict[str, Any], dict[str, Any]]:
        """Stop instead of walking into a known block: put down what the hand holds, report."""
        report = (f"stopped before {act['action']}: {verdict.message} (a known block, {verdict.code}; "
                  f"what would help: {verdict.remedy}) after {len(ctx.state.additions)} additions")
        last = ctx.state.current_reading()
        if last is not None and last.ph is not None:
            report = f"pH {last.ph:.2f}" + (f", EC {last.ec_us_cm:.0f} uS/cm" if last.ec_us_cm is not None else "") + "; " + report
        self.queue.clear()
        if ctx.state.A.holding is not None:
            self.queue.append((f"put {ctx.state.A.holding} back before stopping", action("place", location="home")))
        self.queue.append(("report the result", action("finish", report=report[:2000])))
        intent, first = self.queue.popleft()
        return intent, first, {**why, "stop": True}

    def _screen_dose(self, ctx: OperatorContext, reagent: str, grams: float, least_g: float) -> tuple[float, tuple[str, dict[str, Any], dict[str, Any]] | None]:
        """The largest dose up to ``grams`` that no recorded rule blocks on a dry run of the whole
        addition (fetch the tube, dispense, pour, put back); with a stop proposal when not even
        ``least_g`` is allowed. A block on something other than the amount is left to ``_screen``
        at the step it concerns (its remedy may clear it)."""
        rules = known_rules(ctx.experience)
        if not rules:
            return grams, None

        def hit(g: float) -> tuple[RetrievedExperience, GateVerdict] | None:
            skill = {"action": "add_reagent", "args": {"reagent": reagent, "mass_g": round(g, 4), "target": "beaker"}}
            return dry_block(expand(skill, ctx.inventory, ctx.state), ctx.state, ctx.inventory, rules, ctx.limits)

        full = hit(grams)
        if full is None or full[1].field != "args.mass_g":
            return grams, None
        rec, verdict = full
        self.safety_used.append(rec.id)
        low = hit(least_g)
        if low is not None and low[1].field == "args.mass_g":
            why = {"known_block": verdict.code, "record": rec.id, "check": verdict.message, "dose_g": round(grams, 3)}
            return grams, self._stop_before({"action": "add_reagent"}, low[1], ctx, why)
        lo, hi = least_g, grams
        for _ in range(DOSE_BISECT_STEPS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if hit(mid) is None else (lo, mid)
        return lo, None
