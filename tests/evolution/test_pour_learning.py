"""LabEvolver's pour: per-liquid gains, early stop and approach tilt from remembered pours,
one safe step at a time (the planner part; the trial loop is in test_evolution_trials)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from agents.goals import Goal
from agents.methods import get_method
from agents.policies import make_policy
from agents.policies.operator import RetrievedExperience
from agents.policies.planner.pour import APPROACH_MARGIN_RAD, KP_STEP, TAU_STEP


def _record(err_g, gains, liquid="water", onset=1.2, pour_s=20.0):
    payload = {"gains": gains, "_error_g": err_g, "_onset_tilt_rad": onset, "_pour_s": pour_s}
    return RetrievedExperience(id=f"x{err_g}", kind="skill", text="", payload=payload, condition={"liquid": liquid}, retrieval_score=1.0, record_score=1.0)


@pytest.fixture
def planner():
    p = make_policy("planner")
    p.reset(Goal(task="pour", liquid="water", target_mass_g=20.0), get_method("labevolver"))
    return p


DEFAULT = {"kp": 0.02, "kd": 0.05, "pre_stop_g": 0.0}


def test_an_accurate_pour_is_built_on_one_step_faster_below_the_measured_onset(planner):
    gains, why = planner._learned_pour(SimpleNamespace(experience=[_record(0.01, dict(DEFAULT))]), "water", DEFAULT)
    assert gains["kp"] == pytest.approx(0.02 * KP_STEP, abs=1e-4)
    assert gains["kd"] / gains["kp"] == pytest.approx(2.5 * TAU_STEP, rel=1e-2)
    assert gains["approach_tilt_rad"] == pytest.approx(1.2 - APPROACH_MARGIN_RAD)
    assert gains["pre_stop_g"] == pytest.approx(0.01) and "faster" in why["gains"]


def test_an_overshoot_is_answered_gentler_with_a_larger_early_stop(planner):
    gains, why = planner._learned_pour(SimpleNamespace(experience=[_record(0.3, {"kp": 0.01, "kd": 0.01, "pre_stop_g": 0.05})]), "water", DEFAULT)
    assert gains["kp"] == pytest.approx(0.01) and gains["kd"] > 0.01
    assert gains["pre_stop_g"] == pytest.approx(0.35) and "gentler" in why["gains"]


def test_another_liquids_pours_say_nothing(planner):
    assert planner._learned_pour(SimpleNamespace(experience=[_record(0.01, dict(DEFAULT), liquid="olive_oil")]), "water", DEFAULT) is None
