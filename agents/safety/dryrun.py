"""Dry runs: gate a sequence of actions against the agent's own predicted state, with no lab.

Each action is gated on the state as the agent would believe it after the actions before it
went as planned: the Observer's update rule applied to the feedback a nominal execution would
give (the gripper closes on what was grasped, a pour into the vessel on the balance shows on
the balance, a stir stirs). A semantic skill is expanded and each atomic step gated in turn; a
step that is blocked blocks the whole line and leaves the predicted state as it was before the
line (the same transaction the Observer keeps). Used by ``labconsole validate`` and the console.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from agents.safety import gate as gate_mod
from agents.skills.labskill import ATOMIC_NAMES, TOOLS, expand
from agents.perception.observer import Observer
from agents.state import LabState

_TOOL_NAMES = {t.name for t in TOOLS}


@dataclass
class _Readings:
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
    elif name == "pour" and inventory.get(args["target"], {}).get("location") == "balance":
        fb["balance_g"] = (state.O.balance_g or 0.0) + float(args["mass_g"])
    elif name == "tare":
        fb["balance_g"] = 0.0
    return fb


class DryRun:
    """A predicted agent state that actions are gated against, one at a time."""

    def __init__(self, observer: Observer, state: LabState, inventory: dict[str, dict[str, Any]], limits: dict[str, Any]):
        self.observer, self.state, self.inventory, self.limits = observer, state, inventory, limits

    def step(self, act: Any) -> gate_mod.GateVerdict:
        """Gate ``act`` (atomic, semantic or tool) and, if allowed, advance the predicted state."""
        first = gate_mod.check(act, gate_mod.GateContext(self.state, self.inventory, self.limits))
        if not first.allowed:
            return first
        steps = expand(act, self.inventory, self.state)
        state = self.state
        for atomic in steps:
            verdict = gate_mod.check(atomic, gate_mod.GateContext(state, self.inventory, self.limits))
            if not verdict.allowed:
                if len(steps) > 1:
                    verdict = gate_mod.GateVerdict(False, verdict.layer, verdict.code, verdict.field, f"step {atomic['action']} of {act['action']}: {verdict.message}", verdict.remedy)
                return verdict
            state = self._predict(state, atomic)
        self.state = state
        return first

    def _predict(self, state: LabState, act: dict[str, Any]) -> LabState:
        if act["action"] in _TOOL_NAMES or act["action"] not in ATOMIC_NAMES:
            return state
        fb = nominal_feedback(state, act, self.inventory)
        readings = _Readings(fb.get("balance_g"), True, None, None, state.t_lab)
        return self.observer.update(state, act, True, fb, None, readings)
