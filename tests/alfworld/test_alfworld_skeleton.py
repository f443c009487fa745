"""The household episode on the trial loop's skeleton, on the scripted room (no game engine):
approval through the lab's ``Approver`` protocol, bound to the exact command, and the outer
loop handed in as an ``AfterTrial`` whose result the episode's result carries."""

from __future__ import annotations

import pytest

from agents.household.episode import HouseholdEpisode
from agents.household.methods import get_household_method
from agents.household.outer import outer_loop
from agents.household.policy import PlannerPolicy
from agents.safety.approval import ApprovalPolicy, ApprovalRule, AutoApprover, Decision, action_hash
from memory import ExperienceBank


def _play(room, method: str = "react", **kw):
    events: list[dict] = []
    result = HouseholdEpisode(room, PlannerPolicy(), get_household_method(method), subscribers=[events.append], **kw).run("g-scripted")
    return result, events


def _of(events: list[dict], kind: str) -> list[dict]:
    return [e["data"] for e in events if e["type"] == kind]


def test_a_deny_rule_on_heating_vetoes_every_heat_and_the_heat_task_is_never_won(scripted_room):
    approver = AutoApprover(ApprovalPolicy("never", [ApprovalRule("deny-heat", "deny", "heat")]))
    result, events = _play(scripted_room, approver=approver)
    assert not result.won and result.steps == 20
    vetoes = [d for d in _of(events, "decision") if d["decision"] == "veto"]
    assert vetoes and all(d["by"] == "rule:deny-heat" and d["command"] == "look" for d in vetoes)
    assert not any(c.startswith("heat ") for c in (d["command"] for d in _of(events, "dispatch")))


def test_an_approval_of_another_command_binds_to_nothing_and_the_step_looks_around(scripted_room):
    class ApprovesSomethingElse:
        def decide(self, act, context):
            other = {"action": "go", "command": "go to countertop 1"}
            return Decision("approve", "human", other, action_hash(other))

    result, events = _play(scripted_room, approver=ApprovesSomethingElse(), max_steps=2)
    assert [d["command"] for d in _of(events, "dispatch")] == ["look", "look"]
    assert all(d["refused"]["code"] == "approval.mismatch" for d in _of(events, "decision"))


def test_the_outer_loop_gets_the_episodes_record_and_the_result_carries_what_it_learned(scripted_room):
    bank = ExperienceBank(":memory:", max_records=None)
    method = get_household_method("labevolver")
    result, events = _play(scripted_room, "labevolver", bank=bank, after=outer_loop(method, bank))
    assert result.won and result.trajectory.success and result.trajectory.trial_id == result.trial_id
    assert [s.command for s in result.trajectory.steps if s.allowed] == [d["command"] for d in _of(events, "dispatch")]
    kinds = {e.kind for e in result.learned.experience}
    assert {"skill", "strategy"} <= kinds  # a won heat task: its procedure, and where the mug lay
    assert len(result.learned.changes) == result.memory_changes == len(_of(events, "memory")) > 0
    assert bank.stats()["experiences"] == len(result.learned.experience)
    bank.close()


def test_memp_stores_the_trajectory_as_one_workflow_and_reports_no_maintenance(scripted_room):
    bank = ExperienceBank(":memory:", forgetting=False, max_records=None)
    method = get_household_method("memp")
    result, events = _play(scripted_room, "memp", bank=bank, after=outer_loop(method, bank))
    (workflow,) = result.learned.experience
    assert workflow.payload["workflow"] == [d["command"] for d in _of(events, "dispatch")]
    assert result.learned.changes == [] and result.memory_changes == 0
    assert bank.stats()["experiences"] == 1
    bank.close()


def test_a_frozen_episode_refuses_an_outer_loop(scripted_room):
    bank = ExperienceBank(":memory:")
    method = get_household_method("labevolver")
    with pytest.raises(ValueError, match="frozen"):
        HouseholdEpisode(scripted_room, PlannerPolicy(), method, bank=bank, frozen=True, after=outer_loop(method, bank))
    bank.close()
