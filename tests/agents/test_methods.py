"""Each method on each task, in good faith, through the same gate (the planner policy).

Fast tests run one seed per task and method and pin what makes each method what it is; the
multi-seed figures (``labconsole bench methods``) are the slow test at the end.
"""

from __future__ import annotations

import pytest

from agents.goals import Goal
from labconsole.session import RunSpec, Session, open_lab, run_trial
from tests.agents.helpers import events_of

GOALS = {
    "ph": Goal(task="ph", target_ph=5.0),
    "phec": Goal(task="phec", target_ph=6.0, target_ec_us_cm=300.0),
    "pour": Goal(task="pour", liquid="water", target_mass_g=20.0),
}


@pytest.fixture(scope="module")
def session():
    s = Session(open_lab("lab-1", 0))
    yield s
    s.close()


def _trial(session, task, method, seed=1, memory=None):
    events: list[dict] = []
    if memory is not None:
        from memory import ExperienceBank

        session.bank = ExperienceBank(memory)
    try:
        result = run_trial(session, RunSpec(goal=GOALS[task], method=method, seed=seed, camera_events=False, max_steps=120), subscribers=[events.append])
    finally:
        if memory is not None:
            session.bank.close()
            session.bank = None
    return result, events


def _check_gated(events):
    """Every dispatched action passed the gate right before it (all methods share the gate)."""
    last_gate = None
    for e in events:
        if e["type"] == "gate":
            last_gate = e["data"]
        elif e["type"] == "dispatch":
            assert last_gate is not None and last_gate["allowed"], e
            last_gate = None


@pytest.mark.parametrize("task", ["ph", "phec"])
def test_act_plans_once_and_never_replans(session, task):
    result, events = _trial(session, task, "act")
    _check_gated(events)
    plan = next(e for e in events_of(events, "proposal"))
    assert "plan" in plan["data"]["raw"]
    # The doses come from the plan made before any reading: one measurement ends the plan.
    measures = [e for e in events_of(events, "dispatch") if e["data"]["action"]["action"] == "measure"]
    pours = [e for e in events_of(events, "dispatch") if e["data"]["action"]["action"] == "pour"]
    assert len(measures) == 2 and all(p["seq"] < measures[1]["seq"] for p in pours) and pours
    assert result.report == "one-shot plan executed"


@pytest.mark.parametrize("task", ["ph", "phec"])
def test_react_works_from_raw_readings_without_a_supervisor(session, task):
    result, events = _trial(session, task, "react")
    _check_gated(events)
    assert not events_of(events, "checkpoint")
    assert result.additions >= 2 and result.report, "it titrates step by step and reports"


@pytest.mark.parametrize("task", ["ph", "phec"])
def test_inner_reaches_the_target_with_its_own_model_and_checkpoints(session, task):
    result, events = _trial(session, task, "inner")
    _check_gated(events)
    assert events_of(events, "checkpoint")
    assert result.success, result.to_dict()


def test_labevolver_uses_what_an_earlier_trial_taught_it(session, tmp_path):
    bank = str(tmp_path / "bank.duckdb")
    first, _ = _trial(session, "phec", "labevolver", seed=1, memory=bank)
    second, events = _trial(session, "phec", "labevolver", seed=2, memory=bank)
    _check_gated(events)
    retrieved = events_of(events, "retrieval")[0]["data"]["ids"]
    used = {i for e in events_of(events, "proposal") for i in e["data"]["used_experience"]}
    assert retrieved and used, "the second trial retrieved and used experience"
    assert second.success and second.additions <= first.additions


@pytest.mark.parametrize("method", ["act", "inner"])
def test_pour_is_planned_from_the_source_to_the_balance(session, method):
    result, events = _trial(session, "pour", method)
    _check_gated(events)
    acts = [e["data"]["action"] for e in events_of(events, "dispatch")]
    assert [a["action"] for a in acts[:3]] == ["grasp", "pour", "place"]
    assert acts[0]["args"]["object"] == "source_beaker" and acts[1]["args"]["target"] == "beaker"
    assert {"kp", "kd", "pre_stop_g"} <= set(acts[1]["args"])
    assert "mass_g" in result.final, "judged on the balance"


@pytest.mark.slow
def test_methods_over_five_seeds(tmp_path):
    import argparse

    from labconsole.benchmarks import methods as bench

    args = argparse.Namespace(tasks="ph,phec", methods="act,react,inner,labevolver", seeds=[1, 2, 3, 4, 5], target_ph=None, target_ec=300.0, liquid="water", mass=20.0, max_steps=120, profile_seed=0, trials=False)
    table = {(r["task"], r["method"]): r for r in bench.run(args)["table"]}
    assert table[("phec", "inner")]["success"] >= 0.8 and table[("phec", "labevolver")]["success"] >= 0.8
    assert table[("phec", "labevolver")]["additions"] <= table[("phec", "inner")]["additions"]
    assert table[("ph", "labevolver")]["success"] >= table[("ph", "inner")]["success"]
