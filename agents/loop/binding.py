"""Approval bound to one exact action: the gate, the approval rules and the hash all see one
immutable copy, and only that copy is dispatched.

A proposal is frozen as canonical JSON the moment it is made. Everyone downstream gets a fresh
copy (``FrozenAction.thaw``): the gate, the approver (who may mutate its copy at will: the
loop does not look at it again) and the lab. An edit is a new action, frozen in its turn, and
goes through the gate and the approval rules again before it can be dispatched.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class FrozenAction:
    """An action as JSON (no NaN), with the hash approval binds to (of its canonical form)."""

    text: str  # the action as JSON, in the proposal's own key order
    hash: str

    @classmethod
    def of(cls, act: Any) -> "FrozenAction | None":
        """Freeze ``act``; None if it is no JSON object (a malformed proposal or edit)."""
        if not isinstance(act, dict):
            return None
        try:
            text = json.dumps(act, allow_nan=False)
            canonical = json.dumps(act, sort_keys=True, separators=(",", ":"), allow_nan=False)
        except (TypeError, ValueError):
            return None
        # The same hash as agents.safety.approval.action_hash of the same action.
        return cls(text, hashlib.sha256(canonical.encode()).hexdigest()[:16])

    def thaw(self) -> dict[str, Any]:
        """A fresh, independent copy of the action (mutating it changes nothing here)."""
        return json.loads(self.text)

    @property
    def name(self) -> str | None:
        name = self.thaw().get("action")
        return name if isinstance(name, str) else None


def rules_of(approver: Any) -> Any:
    """The approval rules an approver routes by (``ApprovalPolicy``), or None.

    ``AutoApprover`` and ``InteractiveApprover`` hold theirs as ``policy``; an approver
    without rules (a test double) leaves an edit to the gate alone.
    """
    policy = getattr(approver, "policy", None)
    return policy if callable(getattr(policy, "route", None)) else None
