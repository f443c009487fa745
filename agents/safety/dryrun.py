"""Dry runs: gate a sequence of actions against the agent's own predicted state, with no lab.

Each action is gated on the state as the agent would believe it after the actions before it
went as planned: the Observer's update rule applied to the feedback a nominal execution would
give (the gripper closes on what was grasped, a pour into the vessel on the balance shows on
the balance, a stir stirs). A semantic skill is expanded and each atomic step gated in turn; a
step that is blocked blocks the whole line and leaves the predicted state as it was before the
line (the same transaction the Observer keeps). Used by ``labconsole validate`` and the console,
and by the trial gate's ``proc.not_atomic`` rule, which says which step of a semantic skill
would be blocked.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from agents.perception.observer import Observer
from agents.safety import bench_rules, interface, physical, placement, procedural  # noqa: F401  (register the layers' rules)
from agents.safety.rules import GateContext, GateVerdict, block, rule, run_rules
from agents.skills.labskill import ATOMIC_NAMES, SEMANTIC, TOOLS, expand
from agents.state import LabState

_TOOL_NAMES = {t.name for t in TOOLS}
_SEMANTIC_NAMES = {s.name for s in SEMANTIC}


@dataclass
class NominalReadings:
    """What a nominal execution would show the Observer (no lab)."""

    balance_g: float | None
    balance_stable: bool
    ph: float | None
    ec_us_cm: float | None
    t_lab: float


def nominal_feedback(state: LabState, act: dict[str, Any], inventory: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """What the hardware would report if ``act`` went exactly as asked."""
    name, args = act["action"], act.get("args", {})
    fb: dict[str, Any] = {"holding": state.A.holding, "gripper": state.A.gripper, "balance_g": state.O.balance_g}
    if name == "grasp":
        fb.update(holding=args["object"], gripper="closed")
    elif name == "place":
        fb.update(holding=None, gripper="open")
    elif name == "pour" and getattr(state.obj(args["target"]), "location", None) == "balance":
        fb["balance_g"] = (state.O.balance_g or 0.0) + float(args["mass_g"])
    elif name == "tare":
        fb["balance_g"] = 0.0
    return fb


class DryRun:
    """A predicted agent state that actions are gated against, one at a time."""

    def __init__(self, observer: Observer, state: LabState, inventory: dict[str, dict[str, Any]], limits: dict[str, Any]):
        self.observer, self.state, self.inventory, self.limits = observer, state, inventory, limits

    def _ctx(self, state: LabState) -> GateContext:
        return GateContext(state, self.inventory, self.limits, atomic_only=False)

    def step(self, act: Any) -> GateVerdict:
        """Gate ``act`` (atomic, semantic or tool) and, if allowed, advance the predicted state."""
        first = run_rules(act, self._ctx(self.state))
        if not first.allowed:
            return first
        steps = expand(act, self.inventory, self.state, self.limits)
        state = self.state
        for atomic in steps:
            verdict = run_rules(atomic, self._ctx(state))
            if not verdict.allowed:
                if len(steps) > 1:
                    verdict = GateVerdict(False, verdict.layer, verdict.code, verdict.field, f"step {atomic['action']} of {act['action']}: {verdict.message}", verdict.remedy)
                return verdict
            state = self.predict(state, atomic)
        self.state = state
        return first

    def predict(self, state: LabState, act: dict[str, Any]) -> LabState:
        """The state ``act`` would leave if it went exactly as asked (tools change nothing)."""
        if act["action"] in _TOOL_NAMES or act["action"] not in ATOMIC_NAMES:
            return state
        fb = nominal_feedback(state, act, self.inventory)
        readings = NominalReadings(fb.get("balance_g"), True, None, None, state.t_lab)
        return self.observer.update(state, act, True, fb, None, readings)


@rule("procedural", "proc.not_atomic", "The trial loop dispatches atomic actions and digital tools only: a semantic skill is blocked there, with the verdict of its first step that would be blocked (labconsole validate expands and gates each step).")
def _not_atomic(act: dict[str, Any], ctx: GateContext) -> GateVerdict | None:
    if not ctx.atomic_only or act["action"] not in _SEMANTIC_NAMES:
        return None
    dry = DryRun(Observer(list(ctx.inventory.values())), ctx.state, ctx.inventory, ctx.limits)
    verdict = dry.step(act)
    if not verdict.allowed:
        return replace(verdict, remedy=f"{verdict.remedy} (and propose the atomic steps of {act['action']} one at a time)".strip())
    steps = ", ".join(s["action"] for s in expand(act, ctx.inventory, ctx.state))
    return block("procedural", "proc.not_atomic", "action", f"{act['action']} is a semantic skill; the lab runs atomic actions", f"propose its steps one at a time: {steps}")
