"""Supervisor checkpoints (when, what they say, the retrieval refresh they trigger) and the
digital tools answered on the agent's side."""

from __future__ import annotations

import pytest

from agents.goals import Goal
from agents.loop.supervisor import Supervisor
from agents.skills.toolbox import ToolBox, ToolError
from agents.loop.trial import TrialConfig, TrialRunner
from agents.state import Addition, Reading
from tests.agents.helpers import FakeBank, ScriptedPolicy, events_of

PH = Goal(task="ph", target_ph=5.0)


def test_a_checkpoint_is_due_every_n_steps_and_on_key_events():
    sup = Supervisor(PH, every_steps=3)
    assert [sup.due("wait") for _ in range(3)] == [False, False, True]
    assert sup.due("measure") and sup.due("pour")
    assert sup.due("grasp", ok=False), "a fault is a key event"


def test_a_checkpoint_says_what_was_done_learned_and_remains(state):
    state.additions = [Addition("HCl", 2.0, requested_g=2.0)]
    state.readings = [Reading(ph=7.3, ec_us_cm=226.0, after_additions=0), Reading(ph=6.3, ec_us_cm=220.0, after_additions=1)]
    cp = Supervisor(PH).checkpoint(state, 12, 1, block_codes=["phys.unlocated"], faults=["grasp.missed"])
    assert cp["step"] == 12 and cp["done"] == ["2.000 g HCl"]
    assert any("-0.50 per g" in line for line in cp["learned"])
    assert any("phys.unlocated" in line for line in cp["learned"]) and any("grasp.missed" in line for line in cp["learned"])
    assert cp["remaining"].startswith("pH 6.30 -> 5.00") and 0.4 < cp["progress"] < 0.5
    assert "2.000 g HCl" in cp["summary"] and "remaining" in cp["summary"]


def test_a_checkpoint_after_an_addition_asks_for_a_new_reading(state):
    state.readings = [Reading(ph=7.3, ec_us_cm=226.0, after_additions=0)]
    state.additions = [Addition("HCl", 1.0, requested_g=1.0)]
    assert Supervisor(PH).checkpoint(state, 5, 0)["remaining"].startswith("measure again")


def test_phec_and_pour_checkpoints_track_their_own_targets(state):
    state.readings = [Reading(ph=7.3, ec_us_cm=226.0, after_additions=0)]
    phec = Supervisor(Goal(task="phec", target_ph=6.0, target_ec_us_cm=300.0)).checkpoint(state, 3, 0)
    assert "EC 226 -> 300" in phec["remaining"]
    state.O.balance_g = 15.0
    pour = Supervisor(Goal(task="pour", liquid="water", target_mass_g=20.0)).checkpoint(state, 3, 0)
    assert pour["remaining"].startswith("5.00 g of water") and pour["progress"] == pytest.approx(0.75)


def test_each_checkpoint_refreshes_retrieval_and_reaches_the_next_proposal(sim_lab):
    events: list[dict] = []
    bank = FakeBank()
    policy = ScriptedPolicy([{"action": "wait", "args": {"duration_s": 1.0}}] * 4)
    cfg = TrialConfig(goal=PH, method="labevolver", seed=1, max_steps=5, camera_events=False, supervisor_every=2)
    TrialRunner(sim_lab, policy, cfg, bank=bank, subscribers=[events.append]).run()
    checkpoints = events_of(events, "checkpoint")
    assert [c["data"]["step"] for c in checkpoints] == [2, 4]
    assert bank.retrievals == [0, 2, 4]
    assert policy.contexts[2].checkpoint["step"] == 2


def test_methods_without_a_supervisor_take_no_checkpoints(sim_lab):
    events: list[dict] = []
    cfg = TrialConfig(goal=PH, method="react", seed=1, max_steps=3, camera_events=False, supervisor_every=1)
    TrialRunner(sim_lab, ScriptedPolicy([{"action": "wait", "args": {"duration_s": 1.0}}] * 3), cfg, subscribers=[events.append]).run()
    assert not events_of(events, "checkpoint")


# --------------------------------------------------------------------------- digital tools


def _box(inventory):
    return ToolBox(inventory, sample_ml=50.0)


def test_the_dose_calculator_answers_from_the_agents_own_fitted_model(state, inventory):
    state.readings = [Reading(ph=7.31, ec_us_cm=226.0, after_additions=0)]
    first = _box(inventory).call("dose_calculator", {"reagent": "HCl", "target_ph": 5.0}, state)
    assert first["mass_g"] > 0 and first["predicted_ph"] == pytest.approx(5.0, abs=0.05)
    assert first["strength_factor"] == 1.0 and "label strength" in first["basis"]
    # The acid moved the pH less than the label promised: the refit strength is lower and the
    # next answer asks for more.
    state.additions = [Addition("HCl", first["mass_g"], requested_g=first["mass_g"])]
    state.readings.append(Reading(ph=6.0, ec_us_cm=222.0, after_additions=1))
    second = _box(inventory).call("dose_calculator", {"reagent": "HCl", "target_ph": 5.0}, state)
    assert second["strength_factor"] < 1.0 and second["mass_g"] > 0 and "from later readings" in second["basis"]


def test_the_dose_calculator_refuses_what_its_model_cannot_answer(state, inventory):
    box = _box(inventory)
    with pytest.raises(ToolError) as err:
        box.call("dose_calculator", {"reagent": "water", "target_ph": 5.0}, state)
    assert err.value.code == "tool.bad_reagent"
    with pytest.raises(ToolError) as err:
        box.call("dose_calculator", {"reagent": "HCl"}, state)
    assert err.value.code == "tool.bad_request"


def test_records_and_notes_keep_this_trials_account(state, inventory):
    box = _box(inventory)
    state.additions = [Addition("HCl", 0.5, requested_g=0.5)]
    assert box.call("note", {"text": "acid looks weak"}, state) == {"noted": 1}
    rec = box.call("records", {}, state)
    assert rec["additions"] == [{"reagent": "HCl", "mass_g": 0.5, "requested_g": 0.5}] and rec["notes"] == ["acid looks weak"]
    with pytest.raises(ToolError):
        box.call("note", {"text": "  "}, state)


def test_a_tool_call_in_a_trial_is_answered_and_the_answer_reaches_the_policy(sim_lab):
    events: list[dict] = []
    policy = ScriptedPolicy([{"action": "dose_calculator", "args": {"reagent": "HCl", "target_ph": 5.0}}, {"action": "note", "args": {"text": "checked the dose"}}])
    cfg = TrialConfig(goal=PH, method="inner", seed=1, max_steps=3, camera_events=False)
    runner = TrialRunner(sim_lab, policy, cfg, subscribers=[events.append])
    runner.run()
    first = events_of(events, "dispatch")[0]["data"]
    assert first["ok"] and first["feedback"]["tool"] == "dose_calculator" and first["feedback"]["mass_g"] > 0 and first["lab_time_s"] == 0.0
    assert policy.contexts[1].history[0]["feedback"]["mass_g"] == first["feedback"]["mass_g"]
    assert [n["text"] for n in runner.toolbox.notes] == ["checked the dose"]
