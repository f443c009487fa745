"""Test doubles for trial-level tests: a policy that proposes a fixed script, approvers that
decide as told, and a fake experience bank."""

from __future__ import annotations

from typing import Any, Callable

from agents.safety.approval import Decision, action_hash
from agents.policies.operator import OperatorContext, Proposal


class ScriptedPolicy:
    """Proposes the given actions in order (grasps grounded in the observed pose), then finish."""

    name = "scripted"

    def __init__(self, actions: list[dict[str, Any]]):
        self.actions = list(actions)
        self.contexts: list[OperatorContext] = []

    def reset(self, goal: Any, method: Any) -> None:
        self.i = 0

    def propose(self, ctx: OperatorContext) -> Proposal:
        self.contexts.append(ctx)
        if self.i >= len(self.actions):
            return Proposal("done", {"action": "finish", "args": {"report": "script done"}})
        act = self.actions[self.i]
        self.i += 1
        if act["action"] == "grasp" and "at" not in act["args"]:
            obj = ctx.state.obj(act["args"]["object"])
            if obj is not None and obj.pose is not None:
                act = {"action": "grasp", "args": {**act["args"], "at": obj.pose[:3]}}
        return Proposal(f"script step {self.i}", act)


class ScriptedApprover:
    """Decides with ``fn(act, context) -> Decision`` (or approves)."""

    def __init__(self, fn: Callable[[dict[str, Any], dict[str, Any]], Decision] | None = None):
        self.fn = fn
        self.seen: list[dict[str, Any]] = []

    def decide(self, act: dict[str, Any], context: dict[str, Any]) -> Decision:
        self.seen.append(act)
        if self.fn is None:
            return Decision("approve", "human", act, action_hash(act))
        return self.fn(act, context)


class FakeBank:
    """Counts retrievals; remembers nothing."""

    def __init__(self) -> None:
        self.retrievals: list[int] = []

    def retrieve(self, task: str, goal_text: str, features: dict[str, Any], k: int = 5, trial_id: str = "", step: int = 0) -> list[Any]:
        self.retrievals.append(step)
        return []

    def maintain(self, new: list[Any], used: list[str], success: bool, trial_id: str) -> list[Any]:
        return []

    def feedback(self, ids: list[str], vote: int, reason: str, trial_id: str, step: int) -> list[Any]:
        return []


def events_of(events: list[dict[str, Any]], kind: str) -> list[dict[str, Any]]:
    return [e for e in events if e["type"] == kind]
