"""LabEvolver's pour: per-liquid gains, early stop, approach tilt and drain hold from remembered
pours, one safe step at a time (the planner part; the trial loop is in test_evolution_trials)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from agents.evolution.strategist import Strategist, pour_outcome
from agents.goals import Goal
from agents.loop.trajectory import ActionRecord, Trajectory
from agents.methods import get_method
from agents.policies import make_policy
from agents.policies.operator import RetrievedExperience
from agents.policies.planner.pour import (
    APPROACH_MARGIN_RAD,
    KP_STEP,
    MAX_FLOW_SHARE,
    PRE_STOP_GAIN,
    SHORT_DRAIN_S,
    TAU_STEP,
)


def _record(err_g, gains, liquid="water", onset=1.2, pour_s=20.0, target=20.0, **extra):
    payload = {"gains": gains, "_error_g": err_g, "_onset_tilt_rad": onset, "_pour_s": pour_s, **extra}
    cond = {"liquid": liquid, "target_g": target, "outcome": pour_outcome(err_g, 0.2)}
    return RetrievedExperience(id=f"x{err_g}-{gains['kd']}", kind="skill", text="", payload=payload, condition=cond, retrieval_score=1.0, record_score=1.0)


@pytest.fixture
def planner():
    p = make_policy("planner")
    p.reset(Goal(task="pour", liquid="water", target_mass_g=20.0), get_method("labevolver"))
    return p


DEFAULT = {"kp": 0.02, "kd": 0.05, "pre_stop_g": 0.0}


def _learn(planner, *records):
    return planner._learned_pour(SimpleNamespace(experience=list(records)), "water", DEFAULT, 20.0)


def test_an_accurate_pour_is_built_on_one_step_faster_below_the_measured_onset(planner):
    gains, why = _learn(planner, _record(0.01, dict(DEFAULT)))
    assert gains["kp"] == pytest.approx(0.02 * KP_STEP, abs=1e-4)
    assert gains["kd"] / gains["kp"] == pytest.approx(2.5 * TAU_STEP, rel=1e-2)
    assert gains["approach_tilt_rad"] == pytest.approx(1.2 - APPROACH_MARGIN_RAD)
    assert gains["pre_stop_g"] == pytest.approx(PRE_STOP_GAIN * 0.01, abs=1e-3) and "faster" in why["gains"]
    assert planner.used == [], "the explored gains are not the base record's"


def test_a_faster_pour_stops_earlier_by_the_overrun_it_will_grow(planner):
    gains, _ = _learn(planner, _record(0.0, dict(DEFAULT), _overrun_g=0.05))
    assert gains["pre_stop_g"] == pytest.approx(0.05 * (1 / TAU_STEP**2 - 1), abs=1e-3)


def test_exploring_asks_no_more_flow_than_the_surge_the_balance_measured(planner):
    gains, _ = _learn(planner, _record(0.01, dict(DEFAULT), _flow_peak_g_s=10.0))
    assert gains["kd"] / gains["kp"] == pytest.approx(20.0 / (MAX_FLOW_SHARE * 10.0), rel=1e-2)


def test_a_missed_faster_pour_is_a_ceiling_the_accurate_one_is_exploited(planner):
    ok = _record(0.01, dict(DEFAULT))
    fast = {"kp": 0.017, "kd": 0.017 * 2.5 * TAU_STEP, "pre_stop_g": 0.0}
    gains, why = _learn(planner, ok, _record(0.6, fast))
    assert (gains["kp"], gains["kd"]) == (0.02, 0.05) and why["gains"].startswith("exploit")
    assert planner.used == [ok.id]


def test_a_near_miss_is_repeated_with_its_early_stop_corrected(planner):
    near = {"kp": 0.012, "kd": 0.0105, "pre_stop_g": 0.02}
    gains, why = _learn(planner, _record(0.01, dict(DEFAULT)), _record(0.08, near))
    assert (gains["kp"], gains["kd"]) == (0.012, 0.0105) and gains["pre_stop_g"] == pytest.approx(0.02 + PRE_STOP_GAIN * 0.08)
    assert "near miss" in why["gains"]


def test_a_miss_is_answered_gentler_a_surge_with_a_lower_kp(planner):
    gains, why = _learn(planner, _record(0.3, {"kp": 0.01, "kd": 0.01, "pre_stop_g": 0.05}))
    assert gains["kp"] == pytest.approx(0.01) and gains["kd"] > 0.01 and "gentler" in why["gains"]
    assert gains["pre_stop_g"] == pytest.approx(0.05), "a missed pour's error says nothing about the early stop"
    gains, why = _learn(planner, _record(1.8, dict(DEFAULT), _overrun_g=-3.4))
    assert gains["kp"] == pytest.approx(0.02 * KP_STEP) and gains["kd"] / gains["kp"] == pytest.approx(2.5) and "surge" in why["gains"]


def test_pours_at_another_mass_are_exploited_with_kp_scaled_to_the_larger_mass(planner):
    gains, why = planner._learned_pour(SimpleNamespace(experience=[_record(0.01, dict(DEFAULT), target=10.0)]), "water", DEFAULT, 20.0)
    assert gains["kp"] == pytest.approx(0.01) and gains["kd"] / gains["kp"] == pytest.approx(2.5) and "at 10.0 g" in why["gains"]


def test_the_drain_hold_is_short_when_nothing_dripped_in_it(planner):
    assert _learn(planner, _record(0.01, dict(DEFAULT), _drip_g=0.0))[0]["drain_s"] == SHORT_DRAIN_S
    assert "drain_s" not in _learn(planner, _record(0.01, dict(DEFAULT), _drip_g=0.05))[0]


def test_another_liquids_pours_say_nothing(planner):
    assert _learn(planner, _record(0.01, dict(DEFAULT), liquid="olive_oil")) is None


def test_the_strategist_records_the_first_pour_with_its_outcome_and_flow():
    goal = Goal(task="pour", liquid="water", target_mass_g=20.0)
    fb = {"delivered_g": 19.92, "pour_s": 7.5, "onset_tilt_rad": 1.2, "flow_peak_g_s": 36.0, "overrun_g": 0.05, "drip_g": 0.0, "flow_gain_g_s_rad": 250.0}
    first = ActionRecord(step=2, action={"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, "kp": 0.012, "kd": 0.01, "pre_stop_g": 0.0, "drain_s": 0.6}}, ok=True, feedback=fb)
    topup = ActionRecord(step=6, action={"action": "pour", "args": {"target": "beaker", "mass_g": 0.1, "kp": 0.006, "kd": 0.05, "pre_stop_g": 0.0}}, ok=True, feedback={"delivered_g": 0.1})
    traj = Trajectory(trial_id="t1")
    traj.actions.extend([first, topup])
    [rec] = [e for e in Strategist().extract(traj, goal, "lab-1") if e.kind == "skill"]
    assert rec.condition["outcome"] == "near" and rec.payload["_error_g"] == pytest.approx(-0.08)
    assert rec.payload["gains"]["drain_s"] == 0.6 and rec.payload["_flow_gain_g_s_rad"] == 250.0 and rec.payload["_drip_g"] == 0.0
