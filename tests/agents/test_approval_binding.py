"""Approval bound to one exact action inside the trial loop (issue 14, item 5).

The gate, the approval rules and the hash see one frozen copy of the proposal; what an approver
does to the copy it is shown changes nothing; an edit is a new proposal (gated and checked
against the rules again); a malformed edit is refused with a reason, never a crash.
"""

from __future__ import annotations

import copy

from agents.goals import Goal
from agents.loop.binding import FrozenAction
from agents.loop.trial import TrialConfig, TrialRunner
from agents.safety.approval import ApprovalPolicy, ApprovalRule, Decision, InteractiveApprover, action_hash
from tests.agents.helpers import ScriptedApprover, ScriptedPolicy, events_of

WAIT = {"action": "wait", "args": {"duration_s": 1.0}}
GRASP_ACID = {"action": "grasp", "args": {"object": "tube_acid"}}
DISPENSE = {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 1.0}}
ALLOW_REST = ApprovalRule("allow-rest", "allow")
DENY_DISPENSE = ApprovalRule("deny-dispense", "deny", "dispense", note="no reagent today")


def _run(lab, actions, approver, max_steps):
    events: list[dict] = []
    cfg = TrialConfig(goal=Goal(task="ph", target_ph=5.0), method="inner", seed=1, max_steps=max_steps, camera_events=False)
    runner = TrialRunner(lab, ScriptedPolicy(actions), cfg, approver=approver, subscribers=[events.append])
    return runner, runner.run(), events


def _console(rules, on_request) -> InteractiveApprover:
    """The console's approver, with a 'person' who answers from ``on_request``."""
    approver = InteractiveApprover(ApprovalPolicy("always", rules))
    approver.on_request = lambda act, ctx: on_request(approver, act)
    return approver


def test_a_person_mutating_the_pending_action_in_place_does_not_change_what_is_dispatched(sim_lab):
    proposed = copy.deepcopy(WAIT)

    def mutate_then_approve(approver, act):
        approver.pending["args"]["duration_s"] = 99.0  # the UI writes into the dict it was shown
        approver.resolve("approve")

    runner, _, events = _run(sim_lab, [proposed], _console([ALLOW_REST], mutate_then_approve), max_steps=2)
    assert proposed == WAIT, "the policy's own proposal is untouched"
    assert all(e["data"]["action"]["args"].get("duration_s") != 99.0 for e in events_of(events, "dispatch"))
    # The approval names the mutated action, not the proposal: refused, with a reason.
    assert runner.policy.contexts[1].last_exception["code"] == "approval.mismatch"


def test_an_approver_that_mutates_its_copy_still_gets_the_proposal_dispatched(sim_lab):
    def approve_then_mutate(act, ctx):
        decision = Decision("approve", "human", dict(act), action_hash(act))
        act["args"]["duration_s"] = 99.0
        return decision

    _, _, events = _run(sim_lab, [WAIT], ScriptedApprover(approve_then_mutate), max_steps=1)
    assert [e["data"]["action"] for e in events_of(events, "dispatch")] == [WAIT]


def _grasp_then_edit_wait_into(edit):
    def answer(approver, act):
        if act["action"] == "wait":
            approver.resolve("edit", edit, "more acid")
        else:
            approver.resolve("approve")
    return answer


def test_a_deny_rule_stops_an_edit_into_what_it_denies(sim_lab):
    approver = _console([DENY_DISPENSE, ALLOW_REST], _grasp_then_edit_wait_into(DISPENSE))
    runner, result, events = _run(sim_lab, [GRASP_ACID, WAIT], approver, max_steps=2)
    dispatched = [e["data"]["action"]["action"] for e in events_of(events, "dispatch")]
    assert dispatched == ["grasp"], "the edited dispense never ran"
    regated = [e["data"]["regated"] for e in events_of(events, "decision") if "regated" in e["data"]]
    assert regated and regated[0]["allowed"], "the gate alone would have let the dispense through"
    assert result.vetoes == 1
    denied = [e["data"] for e in events_of(events, "decision") if e["data"]["kind"] == "veto"]
    assert denied and denied[0]["by"] == "rule:deny-dispense" and denied[0]["action"] == DISPENSE


def test_without_the_deny_rule_the_same_edit_is_dispatched(sim_lab):
    approver = _console([ALLOW_REST], _grasp_then_edit_wait_into(DISPENSE))
    _, result, events = _run(sim_lab, [GRASP_ACID, WAIT], approver, max_steps=2)
    assert [e["data"]["action"] for e in events_of(events, "dispatch")][-1] == DISPENSE
    assert result.vetoes == 0


def test_an_edit_that_is_no_json_object_is_refused_with_a_reason(sim_lab):
    approver = _console([ALLOW_REST], lambda a, act: a.resolve("edit", "pour everything in", "faster"))  # type: ignore[arg-type]
    runner, result, events = _run(sim_lab, [WAIT, WAIT], approver, max_steps=2)
    assert not events_of(events, "dispatch")
    refused = [e["data"]["refused"] for e in events_of(events, "decision") if "refused" in e["data"]]
    assert refused and refused[0]["code"] == "approval.bad_edit" and refused[0]["remedy"]
    assert runner.policy.contexts[1].last_exception["code"] == "approval.bad_edit"
    assert result.gate_intercepts == 0 and result.vetoes == 0


def test_a_malformed_edit_object_is_blocked_by_the_gate(sim_lab):
    approver = _console([ALLOW_REST], lambda a, act: a.resolve("edit", {"action": 5}, "typo"))
    runner, result, events = _run(sim_lab, [WAIT], approver, max_steps=1)
    assert not events_of(events, "dispatch") and result.gate_intercepts == 1
    assert runner.trajectory.blocks[0].code == "intf.malformed"


def test_the_frozen_copy_hashes_like_the_approval_and_thaws_independently():
    frozen = FrozenAction.of(WAIT)
    assert frozen is not None and frozen.hash == action_hash(WAIT)
    copy_ = frozen.thaw()
    copy_["args"]["duration_s"] = 5.0
    assert frozen.thaw() == WAIT
    assert FrozenAction.of("wait") is None and FrozenAction.of({"action": "wait", "args": {"duration_s": float("nan")}}) is None
