"""Asking the person at the bench for help: who answers, what the lab does, what the record says."""

from __future__ import annotations

import pytest

from agents.goals import Goal
from agents.loop.assistance import LabAssistant, NoAssistant, assistant_for
from agents.loop.trial import TrialConfig, TrialRunner
from tests.agents.helpers import ScriptedPolicy, events_of

ASK = {"action": "request_assistance", "args": {"request": "move_into_reach", "target": "station_acid", "reason": "the acid station is out of the arm's reach"}}


@pytest.fixture(scope="module")
def far_lab():
    from sim import Lab, LabCfg
    from sim.variants import apply_variants

    lab = Lab(apply_variants(("out_of_reach",), LabCfg()))
    yield lab
    lab.close()


def _run(lab, assistant, actions):
    events: list[dict] = []
    cfg = TrialConfig(goal=Goal(task="ph", target_ph=5.0), method="inner", seed=1, max_steps=len(actions) + 2, camera_events=False)
    result = TrialRunner(lab, ScriptedPolicy(actions), cfg, subscribers=[events.append], assistant=assistant).run()
    return result, events


def test_a_lab_assistant_does_the_job_and_the_trials_record_says_who_did(far_lab):
    result, events = _run(far_lab, LabAssistant(), [ASK])
    asked = events_of(events, "assistance")
    assert [e["data"].get("answer") for e in asked] == [None, "done"] and asked[1]["data"]["by"] == "lab assistant (auto)"
    assert result.assistance_requests == 1 and result.trajectory.assistance[0]["answer"] == "done"
    # The camera looked again after a person moved things: the tube is where the assistant put it.
    tube = result.trajectory.state.obj("tube_acid")
    assert tube.confidence >= 0.5 and tube.pose[:2] == pytest.approx([-0.2, 0.12], abs=0.01)


def test_nobody_to_help_is_a_fault_to_replan_from_and_the_gate_refuses_asking_again(far_lab):
    result, events = _run(far_lab, NoAssistant(), [ASK, ASK])
    dispatched = [e["data"] for e in events_of(events, "dispatch") if e["data"]["action"]["action"] == "request_assistance"]
    assert dispatched[0]["fault"] == "assist.cannot" and len(dispatched) == 1
    assert result.trajectory.assistance[0] == {"step": 1, "request": ASK["args"], "answer": "cannot", "by": "nobody (--assistant never)", "note": "no one is at the bench to help"}
    assert [b.code for b in result.trajectory.blocks] == ["proc.assist_declined"]
    # Nothing moved: the station is still out of reach.
    assert far_lab.site_pos("station_acid_nozzle")[:2].tolist() == pytest.approx([-0.58, -0.24])


def test_a_new_bottle_for_one_that_is_not_low_is_refused_before_anyone_is_asked(far_lab):
    ask = {"action": "request_assistance", "args": {"request": "replace_bottle", "target": "station_water", "reason": "a new water bottle, please"}}
    result, _ = _run(far_lab, LabAssistant(), [ask])
    assert [b.code for b in result.trajectory.blocks] == ["phys.bottle_not_low"] and result.assistance_requests == 0


def test_headless_assistants_are_named_and_an_unknown_one_is_refused_with_the_list():
    assert isinstance(assistant_for("auto"), LabAssistant) and isinstance(assistant_for("never"), NoAssistant)
    with pytest.raises(ValueError, match="use one of: auto, never"):
        assistant_for("sometimes")
