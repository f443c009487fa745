"""What one step of the trial loop can come to, as types the loop handles in one place.

``TrialRunner.step`` returns one of these; ``TrialRunner.run`` keeps stepping while the
outcome does not end the trial (``Finished``, ``Stopped``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from agents.loop.trajectory import Block, Veto


@dataclass(frozen=True)
class Blocked:
    """The gate refused the action (the proposal, an edit, or the approved action against a
    state that moved on while a person decided)."""

    block: Block
    action: Any  # the action the gate refused, as it was proposed or edited
    #: What the step record says about it: ``edited`` or ``regated``.
    flags: dict[str, bool] = field(default_factory=dict)

    def exception(self) -> dict[str, Any]:
        return {"source": "gate", **{k: v for k, v in self.block.to_dict().items() if k not in ("action", "step")}}


@dataclass(frozen=True)
class Vetoed:
    """A person or an approval rule refused the action."""

    veto: Veto
    action: Any  # the refused action, as proposed (or as a person edited it)
    #: Whether the experience behind the proposal loses a vote (not for a rule refusing a
    #: person's own edit: that edit was not the experience's doing).
    downvote: bool = True

    def exception(self) -> dict[str, Any]:
        return {"source": "human", "layer": "human", "code": "human.veto", "message": self.veto.reason or "vetoed", "remedy": "propose something else"}


@dataclass(frozen=True)
class Refused:
    """Approval could not be bound to one exact action (a malformed edit, an approval of some
    other action): nothing is dispatched, and the reason goes back to the policy."""

    code: str
    message: str
    remedy: str
    action: Any = None

    def exception(self) -> dict[str, Any]:
        return {"source": "approval", "layer": "approval", "code": self.code, "message": self.message, "remedy": self.remedy}

    def to_dict(self) -> dict[str, Any]:
        return {"code": self.code, "message": self.message, "remedy": self.remedy}


@dataclass(frozen=True)
class Dispatched:
    """The action ran in the lab (or as a digital tool); ``ok`` says whether it succeeded."""

    action: dict[str, Any]
    ok: bool
    feedback: dict[str, Any]

    def exception(self) -> dict[str, Any] | None:
        if self.ok:
            return None
        return {"source": "dispatch", "layer": "dispatch", "code": self.feedback.get("fault"), "message": self.feedback.get("message"), "remedy": "replan from the fault"}


@dataclass(frozen=True)
class Finished:
    """A dispatched ``finish``: the policy reports the trial done."""

    report: str


@dataclass(frozen=True)
class Stopped:
    """The trial ends without a finish: stopped from the console, or an approver that keeps
    vetoing."""

    report: str


Outcome = Blocked | Vetoed | Refused | Dispatched | Finished | Stopped
