"""Replanning from a block, a veto or a lab fault: a way round, never the same action again.

``RecoverySteps`` is the planner's part that turns an exception (the gate's verdict: layer,
rule code, remedy; a person's veto with its reason; a fault the lab reported) into a plan
(methods with structured state: Inner-only and LabEvolver):

1. What is the problem? The code and the action it refused. A code that says the way being
   tried failed (a request answered "cannot", a spare that is gone) or the same code again right
   after a way was taken means that way did not get round the problem it was for: the next way
   round *that* problem is tried.
2. The ways round it (``ways.WAYS``), in order, each built for this bench from the state or
   skipped when the bench does not offer it, each tried once per problem. After a way the
   task's own logic plans again from the new state.
3. No way left: put down what the hand holds and finish with a report of what blocked and what
   was tried (the goal is not reached, and the trial counts as a failure).

The action that was blocked is never proposed again unchanged right after its block: the
planner checks its own proposal against it and takes the next way instead. Every step of a way
is tagged on its proposal (``Proposal.recovery``), so the trajectory says which way was taken
for which rule, and the Strategist keeps the one that worked.
"""

from __future__ import annotations

import re
from typing import Any

from agents.policies.operator import OperatorContext
from agents.policies.planner.ways import WAY_FAILED, Problem, Way, way_named, ways_for
from agents.skills.labskill import action

#: Lab faults of the hand that cut a way round short without refusing it.
HAND_FAULTS = frozenset({"grasp.missed", "grasp.one_finger", "grasp.blocked", "grasp.slipped", "object.dropped", "motion.collision"})
#: How often a way the hand cut short is tried again for one problem.
MAX_WAY_RETRIES = 1

#: How a recovery step's intent starts: ``recover <code> by <way>: ...``.
RECOVER_INTENT = re.compile(r"^recover (?P<code>\S+) by (?P<name>\S+): ")


def recovery_tag(intent: str) -> dict[str, str] | None:
    """``{"for": code, "name": way}`` of a recovery step's intent, else None."""
    m = RECOVER_INTENT.match(intent)
    return {"for": m.group("code"), "name": m.group("name")} if m else None


def same_action(a: Any, b: Any) -> bool:
    """The same action with the same arguments (a grasp's grounded point aside)."""
    if not isinstance(a, dict) or not isinstance(b, dict) or a.get("action") != b.get("action"):
        return False
    strip = lambda d: {k: v for k, v in (d.get("args") or {}).items() if not (d.get("action") == "grasp" and k == "at")}  # noqa: E731
    return strip(a) == strip(b)


class RecoverySteps:
    """The planner's replanning from exceptions; mixed into ``PlannerPolicy`` (its queue,
    ``_enqueue`` and method)."""

    def _reset_recovery(self) -> None:
        self.tried: dict[str, list[str]] = {}  # problem key -> ways taken for it
        self.recovering: Problem | None = None  # the problem the last way was taken for
        self.caps: dict[str, float] = {}  # reagent or target -> most g a dose may be (a veto, a low bottle)
        self.last_proposed: dict[str, Any] | None = None
        self.last_blocked: tuple[dict[str, Any], dict[str, Any]] | None = None  # (action, exception)
        self.ways_taken: list[dict[str, str]] = []
        self.retried: dict[str, int] = {}  # problem key -> ways retried after the hand failed them

    def _recover(self, exc: dict[str, Any], ctx: OperatorContext) -> bool:
        """Plan a way round ``exc`` into the queue; False when no way is known for its code
        (the task's own replanning goes on), True when a way or a stop is queued."""
        code = str(exc.get("code") or "unknown")
        blocked = dict(self.last_proposed or {})
        if exc.get("source") in ("gate", "human"):
            self.last_blocked = (blocked, exc)
        if self.recovering is not None and code in HAND_FAULTS:
            # The way round was cut short by the hand (a grasp that did not hold, a collision on
            # the way down), not refused: when the problem comes back, the same way is tried once
            # more, after the generic handling has looked again and put down what is held.
            tried = self.tried.get(self.recovering.key, [])
            if tried and self.retried.get(self.recovering.key, 0) < MAX_WAY_RETRIES:
                self.retried[self.recovering.key] = self.retried.get(self.recovering.key, 0) + 1
                tried.pop()
            return False
        if self.recovering is not None and (code in WAY_FAILED or code == self.recovering.code):
            problem = self.recovering  # the way taken did not get round it: the next one
        else:
            problem = Problem(code, blocked, exc)
        if not ways_for(problem.code):
            self.recovering = None
            return False
        return self._next_way(problem, ctx)

    def _next_way(self, problem: Problem, ctx: OperatorContext, prefer: str | None = None) -> bool:
        """Take the first way round ``problem`` not tried yet (``prefer`` first), else stop."""
        tried = self.tried.setdefault(problem.key, [])
        builders = list(ways_for(problem.code))
        first = way_named(prefer) if prefer else None
        if first is not None:
            builders = [first, *(b for b in builders if b is not first)]
        for build in builders:
            way = build(problem, ctx)
            if way is None or way.name in tried:
                continue
            tried.append(way.name)
            self._take(way, problem, ctx)
            return True
        self._no_way_round(problem, ctx, tried)
        return True

    def _has_way(self, problem: Problem, ctx: OperatorContext) -> bool:
        """Whether this bench offers a way round ``problem`` not tried yet."""
        tried = self.tried.get(problem.key, [])
        return any((w := b(problem, ctx)) is not None and w.name not in tried for b in ways_for(problem.code))

    def _take(self, way: Way, problem: Problem, ctx: OperatorContext) -> None:
        self.queue.clear()
        self.recovering = problem
        self.ways_taken.append({"for": problem.code, "name": way.name})
        if way.cap is not None:
            what, grams = way.cap
            self.caps[what] = min(grams, self.caps.get(what, grams))
        for intent, skill in way.steps:
            self._enqueue(f"recover {problem.code} by {way.name}: {intent}", skill, ctx)

    def _no_way_round(self, problem: Problem, ctx: OperatorContext, tried: list[str]) -> None:
        """Nothing on this bench gets round ``problem``: put down, report, finish (a failure)."""
        self.queue.clear()
        self.recovering = None
        message = str(problem.exc.get("message") or problem.code)[:300]
        report = f"stopped: no way round {problem.code} on this bench ({message}); tried: {', '.join(tried) or 'nothing this bench offers'}"
        held = ctx.state.A.holding
        if held is not None:
            self.queue.append((f"put {held} back before stopping", action("place", location="home")))
        self.queue.append(("report why the goal cannot be reached here", action("finish", report=report[:2000])))

    def _not_again(self, intent: str, act: dict[str, Any], ctx: OperatorContext) -> tuple[str, dict[str, Any]]:
        """``(intent, act)``, unless ``act`` is the action just blocked: then the next way round
        its block (or the stop) instead."""
        last = self.last_blocked
        if last is None or not same_action(act, last[0]) or act.get("action") == "finish":
            if act.get("action") != "finish" and recovery_tag(intent) is None:
                self.last_blocked = None
            return intent, act
        blocked, exc = last
        self.last_blocked = None
        problem = self.recovering if self.recovering is not None and self.recovering.code == exc.get("code") else Problem(str(exc.get("code")), blocked, exc)
        self._next_way(problem, ctx) if ways_for(problem.code) else self._no_way_round(problem, ctx, [])
        return self.queue.popleft()

    def _capped(self, what: str, grams: float) -> float:
        """``grams`` within the cap a veto or a low bottle put on ``what``."""
        cap = self.caps.get(what)
        return grams if cap is None else min(grams, cap)
