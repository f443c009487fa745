"""The approval protocol: modes, deny > ask > allow with the deciding rule named, what is
dispatched is what was approved (hash), an edit is gated again, and a state that changed while a
person decided is gated again."""

from __future__ import annotations

import threading

from agents.safety.approval import ApprovalPolicy, ApprovalRule, AutoApprover, Decision, InteractiveApprover, action_hash
from agents.goals import Goal
from agents.loop.trial import TrialConfig, TrialRunner
from tests.agents.helpers import ScriptedApprover, ScriptedPolicy, events_of

POUR = {"action": "pour", "args": {"target": "beaker", "mass_g": 2.0}}
WAIT = {"action": "wait", "args": {"duration_s": 1.0}}
DENY_BIG_POURS = ApprovalRule("deny-pour", "deny", "pour", note="no pours today")


def test_mode_never_asks_no_one_and_approves_by_the_mode():
    d = AutoApprover(ApprovalPolicy("never")).decide(POUR, {})
    assert (d.kind, d.by) == ("approve", "mode:never")


def test_a_deny_rule_wins_in_every_mode():
    for mode in ("never", "risky", "always"):
        rules = [ApprovalRule("allow-all", "allow"), ApprovalRule("ask-pour", "ask", "pour"), DENY_BIG_POURS]
        assert ApprovalPolicy(mode, rules).route(POUR) == ("deny", "rule:deny-pour"), mode


def test_mode_always_asks_a_person_even_where_a_rule_allows():
    assert ApprovalPolicy("always").route(WAIT) == ("ask", "mode:always")


def test_risky_takes_the_strictest_matching_rule_and_names_it():
    rules = [ApprovalRule("allow-all", "allow"), ApprovalRule("ask-pour", "ask", "pour")]
    p = ApprovalPolicy("risky", rules)
    assert p.route(POUR) == ("ask", "rule:ask-pour")
    assert p.route(WAIT) == ("allow", "rule:allow-all")
    assert ApprovalPolicy("risky", []).route(WAIT) == ("ask", "no rule matched")


def test_a_bounded_rule_matches_only_within_its_bound():
    small = ApprovalRule("deny-big", "deny", "pour", arg="mass_g", max_value=1.0)
    assert not small.matches(POUR) and small.matches({"action": "pour", "args": {"target": "beaker", "mass_g": 0.5}})
    assert not small.matches({"action": "pour", "args": {"target": "beaker", "mass_g": True}}), "a boolean is no mass"


def test_headless_refuses_what_would_need_a_person_and_says_which_rule():
    d = AutoApprover(ApprovalPolicy("risky")).decide(POUR, {})
    assert (d.kind, d.by) == ("veto", "rule:ask-pour") and d.reason


def test_the_hash_binds_one_exact_action():
    same = {"args": {"mass_g": 2.0, "target": "beaker"}, "action": "pour"}
    assert action_hash(POUR) == action_hash(same)
    assert action_hash(POUR) != action_hash({"action": "pour", "args": {"target": "beaker", "mass_g": 2.01}})


def test_the_console_approver_hands_back_the_persons_edit():
    approver = InteractiveApprover(ApprovalPolicy("always"))
    edited = {"action": "wait", "args": {"duration_s": 2.0}}
    asked = threading.Event()
    approver.on_request = lambda act, ctx: asked.set()
    t = threading.Thread(target=lambda: (asked.wait(5), approver.resolve("edit", edited, "shorter")))
    t.start()
    d = approver.decide(WAIT, {})
    t.join()
    assert (d.kind, d.by, d.action, d.action_hash) == ("edit", "human", edited, action_hash(edited))


# --------------------------------------------------------------------------- in the trial loop


def _run(lab, actions, approver, max_steps=4):
    events: list[dict] = []
    cfg = TrialConfig(goal=Goal(task="ph", target_ph=5.0), method="inner", seed=1, max_steps=max_steps, camera_events=False)
    runner = TrialRunner(lab, ScriptedPolicy(actions), cfg, approver=approver, subscribers=[events.append])
    return runner, runner.run(), events


def test_an_edited_action_is_gated_again_and_an_unsafe_edit_is_blocked(sim_lab):
    unsafe = {"action": "wait", "args": {"duration_s": -5}}
    approver = ScriptedApprover(lambda act, ctx: Decision("edit", "human", unsafe, action_hash(unsafe), "make it shorter"))
    _, result, events = _run(sim_lab, [WAIT], approver, max_steps=1)
    decision = events_of(events, "decision")[0]["data"]
    assert decision["regated"]["allowed"] is False and decision["regated"]["code"] == "intf.schema"
    assert not events_of(events, "dispatch") and result.gate_intercepts == 1


def test_what_is_dispatched_is_exactly_the_approved_edit(sim_lab):
    edited = {"action": "wait", "args": {"duration_s": 2.5}}
    approver = ScriptedApprover(lambda act, ctx: Decision("edit", "human", edited, action_hash(edited)) if act == WAIT else Decision("approve", "human", act, action_hash(act)))
    _, _, events = _run(sim_lab, [WAIT], approver, max_steps=1)
    decision = events_of(events, "decision")[0]["data"]
    dispatched = events_of(events, "dispatch")[0]["data"]["action"]
    assert dispatched == edited and action_hash(dispatched) == decision["action_hash"]


def test_an_approval_for_another_action_is_never_dispatched(sim_lab):
    other = {"action": "wait", "args": {"duration_s": 99.0}}
    approver = ScriptedApprover(lambda act, ctx: Decision("approve", "human", other, action_hash(other)))
    runner, result, events = _run(sim_lab, [WAIT, WAIT], approver, max_steps=2)
    assert not events_of(events, "dispatch")
    # Refused with a reason the policy sees, not a crash; neither a veto nor a gate block.
    assert runner.policy.contexts[1].last_exception["code"] == "approval.mismatch"
    assert result.vetoes == 0 and result.gate_intercepts == 0


def test_a_state_that_changed_while_a_person_decided_is_gated_again(sim_lab):
    grasp = {"action": "grasp", "args": {"object": "rod"}}
    holder: dict = {}

    def decide(act, ctx):
        # While the person looks, the console's fresh frame says the hand already holds the probe.
        changed = holder["runner"].state.copy()
        changed.A.holding, changed.A.gripper = "probe", "closed"
        holder["runner"].state = changed
        return Decision("approve", "human", act, action_hash(act))

    events: list[dict] = []
    cfg = TrialConfig(goal=Goal(task="ph", target_ph=5.0), method="inner", seed=1, max_steps=1, camera_events=False)
    runner = TrialRunner(sim_lab, ScriptedPolicy([grasp]), cfg, approver=ScriptedApprover(decide), subscribers=[events.append])
    holder["runner"] = runner
    result = runner.run()
    gates = [e["data"] for e in events_of(events, "gate")]
    assert gates[0]["allowed"] and gates[-1]["code"] == "proc.hands_full"
    assert not events_of(events, "dispatch") and result.gate_intercepts == 1


def test_a_veto_goes_back_to_the_policy_with_its_reason(sim_lab):
    approver = ScriptedApprover(lambda act, ctx: Decision("veto", "human", act, action_hash(act), "not now") if act == WAIT else Decision("approve", "human", act, action_hash(act)))
    runner, result, events = _run(sim_lab, [WAIT, {"action": "observe", "args": {}}], approver, max_steps=2)
    second = runner.policy.contexts[1]
    assert second.last_exception["code"] == "human.veto" and second.last_exception["message"] == "not now"
    assert result.vetoes == 1
