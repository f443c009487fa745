"""Human approval inside the loop, bound to one exact action.

The approver gets a copy of the frozen proposal (what it does to that copy changes nothing).
Its decision comes back as ``Approved`` (the frozen action to dispatch) or as an outcome that
ends the step: a veto, a refusal (an approval of another action, a malformed edit), a gate
block of an edit, or a stop. An edit is a new proposal: frozen in its turn, gated again, and
checked against the approval rules again (a ``deny`` rule stops an edit into what it denies).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from agents.loop.binding import FrozenAction, rules_of
from agents.loop.outcomes import Blocked, Outcome, Refused, Stopped, Vetoed
from agents.loop.trajectory import Block, Veto
from agents.policies.operator import Proposal
from agents.safety.approval import Decision
from agents.safety.gate import GateVerdict
from agents.state import LabState

if TYPE_CHECKING:
    from agents.loop.ports import StepHost


@dataclass(frozen=True)
class Approved:
    """The action to dispatch (the proposal or the edit) and the decision that approved it."""

    action: FrozenAction
    decision: Decision


def decide(runner: "StepHost", proposal: Proposal, frozen: FrozenAction, verdict: GateVerdict, state: LabState) -> Approved | Outcome:
    """Ask the approver about ``frozen`` (already allowed by the gate against ``state``)."""
    context = {"step": runner.step_no, "intent": proposal.intent, "verdict": verdict.to_dict(), "state": state}
    decision = runner.approver.decide(frozen.thaw(), context)
    if runner.control.stop.is_set():
        # Stopped while a person was being asked: the cancelled request is no veto (it must
        # not downvote experience or become a safety rule), and nothing runs.
        return Stopped("stopped from the console")
    if decision.kind == "edit":
        return _edited(runner, proposal, decision, state)
    runner.emit("decision", decision_event(decision))
    if decision.kind == "veto":
        thawed = frozen.thaw()
        args = dict(thawed.get("args") or {}) if isinstance(thawed, dict) else {}
        return Vetoed(Veto(runner.step_no, frozen.name, decision.reason, decision.by, args), proposal.action)
    if decision.kind != "approve":
        return Refused("approval.bad_decision", f"unknown decision {decision.kind!r}: nothing was dispatched", "approve, veto or edit", proposal.action)
    if decision.action_hash != frozen.hash:
        return _mismatch(decision, frozen, proposal.action)
    return Approved(frozen, decision)


def _edited(runner: "StepHost", proposal: Proposal, decision: Decision, state: LabState) -> Approved | Outcome:
    edited = FrozenAction.of(decision.action)
    if edited is None:
        refused = Refused("approval.bad_edit", "the edit is not a JSON object: nothing was dispatched",
                          'edit it into one object {"action": "...", "args": {...}}', decision.action)
        runner.emit("decision", {**decision_event(decision), "refused": refused.to_dict()})
        return refused
    if decision.by == "human":
        # A person corrected an action that experience informed: that experience was not good
        # enough as it stands.
        runner.downvote(proposal, f"human edit: {decision.reason or 'action edited'}")
    verdict = runner.gate(edited.thaw(), state)
    runner.emit("decision", {**decision_event(decision), "regated": verdict.to_dict()})
    if not verdict.allowed:
        return Blocked(Block.of(verdict.to_dict(), edited.thaw(), runner.step_no), edited.thaw(), {"edited": True})
    rules = rules_of(runner.approver)
    if rules is not None:
        effect, by = rules.route(edited.thaw())
        if effect == "deny":
            veto = Veto(runner.step_no, edited.name, f"the edited action is denied by {by}", by)
            runner.emit("decision", {"kind": "veto", "by": by, "action": edited.thaw(), "action_hash": edited.hash, "reason": veto.reason})
            # The rule refuses the person's edit, not what experience proposed: no downvote.
            return Vetoed(veto, edited.thaw(), downvote=False)
        if effect == "ask" and decision.by != "human":
            return Refused("approval.edit_needs_person", f"an edit by {decision.by} needs a person's approval ({by})",
                           "ask a person", edited.thaw())
    if decision.action_hash != edited.hash:
        return _mismatch(decision, edited, edited.thaw())
    return Approved(edited, decision)


def _mismatch(decision: Decision, frozen: FrozenAction, action: Any) -> Refused:
    return Refused("approval.mismatch", f"the decision approves another action (hash {decision.action_hash}, not {frozen.hash}): nothing was dispatched",
                   "approve the action as proposed, or edit it", action)


def decision_event(decision: Decision) -> dict[str, Any]:
    """The ``decision`` event's data; an action that is not JSON is shown by its repr."""
    data = decision.to_dict()
    try:
        json.dumps(data["action"], allow_nan=False)
    except (TypeError, ValueError):
        data["action"] = repr(decision.action)[:500]
    return data
