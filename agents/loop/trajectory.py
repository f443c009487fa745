"""The trajectory tau of one trial: what the inner loop did, as the outer loop reads it.

Data flows one way: every dispatched action carries the experience ids its proposal used, so
the Strategist reads which experience informed a dose instead of inferring it backwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from agents.goals import Goal
from agents.state import LabState


@dataclass(frozen=True)
class ActionRecord:
    """One dispatched action and what came back."""

    step: int
    action: dict[str, Any]
    ok: bool
    feedback: dict[str, Any]
    #: Experience ids the proposal of this action cited (``Proposal.used_experience``).
    used_experience: tuple[str, ...] = ()
    #: Additions in the agent's state after this action: the action that raised the count
    #: delivered that addition.
    additions: int = 0
    #: The intent the proposal gave for it (``u_t``), and the lab clock when it came back (s).
    intent: str = ""
    t_lab: float | None = None
    #: The recovery this action was a step of (``Proposal.recovery``), or None.
    recovery: dict[str, str] | None = None

    def observed(self) -> dict[str, Any]:
        """The raw (action, result) pair a policy sees in ``OperatorContext.history``."""
        return {"step": self.step, "action": self.action, "ok": self.ok, "feedback": self.feedback}

    def to_dict(self) -> dict[str, Any]:
        return {**self.observed(), "used_experience": list(self.used_experience), "additions": self.additions, "intent": self.intent, "t_lab": self.t_lab,
                "recovery": None if self.recovery is None else dict(self.recovery)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ActionRecord":
        t_lab = d.get("t_lab")
        return cls(step=int(d.get("step", 0)), action=dict(d.get("action") or {}), ok=bool(d.get("ok")), feedback=dict(d.get("feedback") or {}),
                   used_experience=tuple(d.get("used_experience") or ()), additions=int(d.get("additions", 0)), intent=str(d.get("intent") or ""),
                   t_lab=float(t_lab) if t_lab is not None else None, recovery=dict(d["recovery"]) if isinstance(d.get("recovery"), dict) else None)


@dataclass(frozen=True)
class Block:
    """A gate block: the verdict's layer, code, field, message and remedy, and the action type."""

    step: int
    action: str | None
    code: str | None
    layer: str | None = None
    field: str | None = None
    message: str = ""
    remedy: str = ""

    @classmethod
    def of(cls, verdict: dict[str, Any], action: Any, step: int) -> "Block":
        name = action.get("action") if isinstance(action, dict) else None
        return cls(step=step, action=name if isinstance(name, str) else None, code=verdict.get("code"), layer=verdict.get("layer"),
                   field=verdict.get("field"), message=verdict.get("message", ""), remedy=verdict.get("remedy", ""))

    def to_dict(self) -> dict[str, Any]:
        return {"allowed": False, "layer": self.layer, "code": self.code, "field": self.field, "message": self.message, "remedy": self.remedy,
                "action": self.action, "step": self.step}


@dataclass(frozen=True)
class Veto:
    """A refusal by a person or an approval rule, with its reason."""

    step: int
    action: str | None
    reason: str
    by: str
    #: The refused action's arguments (what a person refused: the amount, the reagent).
    args: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"action": self.action, "reason": self.reason, "step": self.step, "by": self.by, "args": dict(self.args)}


@dataclass
class Trajectory:
    """tau: the trial's dispatched actions, blocks, vetoes and notes, and where it ended."""

    trial_id: str
    #: The goal the trial worked toward.
    goal: Goal | None = None
    #: Reagent -> the concentration its bottle's label claims (mol/L), from the inventory.
    labels: dict[str, float] = field(default_factory=dict)
    #: What the sheet said of the bench at the start: the sample's vessel (``sample_vessel_ml``,
    #: its capacity) and volume (``sample_ml``), the facts physics-scoped safety records hold under.
    bench: dict[str, Any] = field(default_factory=dict)
    actions: list[ActionRecord] = field(default_factory=list)
    blocks: list[Block] = field(default_factory=list)
    vetoes: list[Veto] = field(default_factory=list)
    notes: list[dict[str, Any]] = field(default_factory=list)
    #: Requests for help and their answers (``agents.loop.assistance``), in order.
    assistance: list[dict[str, Any]] = field(default_factory=list)
    #: Every experience id any proposal cited, dispatched or not (the bank credits them).
    used: set[str] = field(default_factory=set)
    #: Every experience id any retrieval of the trial returned, in the order first seen.
    retrieved: dict[str, None] = field(default_factory=dict)
    state: LabState = field(default_factory=LabState)
    success: bool = False
    steps: int = 0

    def history(self) -> list[dict[str, Any]]:
        """The raw (action, result) pairs, as policies see them."""
        return [a.observed() for a in self.actions]

    def used_experience(self) -> list[str]:
        return sorted(self.used)

    def used_for_addition(self, index: int) -> tuple[str, ...] | None:
        """The experience ids behind the action that delivered addition ``index`` (0-based).

        None when no recorded action delivered it.
        """
        return next((a.used_experience for a in self.actions if a.additions > index), None)

    def to_dict(self) -> dict[str, Any]:
        return {"trial_id": self.trial_id, "goal": self.goal.to_dict() if self.goal is not None else None, "labels": dict(self.labels), "bench": dict(self.bench), "actions": [a.to_dict() for a in self.actions],
                "blocks": [b.to_dict() for b in self.blocks], "vetoes": [v.to_dict() for v in self.vetoes], "notes": list(self.notes), "assistance": list(self.assistance),
                "used": sorted(self.used), "retrieved": list(self.retrieved), "state": self.state.to_dict(), "success": self.success, "steps": self.steps}
