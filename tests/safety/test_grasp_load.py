"""``phys.grasp_load``: a grasp's force must hold what the agent believes the object weighs."""

from __future__ import annotations

import pytest

from agents.safety.gate import GateContext, check
from agents.skills.labskill import grip_force_needed_n, planned_grip_force_n
from agents.state import LabObject, LabState
from sim.grasp import gripper_datasheet

GRIPPER = gripper_datasheet()
SHEET = {
    "beaker_2": {"id": "beaker_2", "kind": "beaker", "capacity_ml": 250.0, "radius_m": 0.0325, "height_m": 0.095, "mass_g": 62.0, "location": "bench"},
    "rod": {"id": "rod", "kind": "rod", "height_m": 0.18, "radius_m": 0.006, "mass_g": 12.0, "location": "holder"},
}
LIMITS = {"reach_min": [-0.46, -0.16, 0.0], "reach_max": [0.46, 0.34, 0.42], "gripper": GRIPPER}


def _state(sample_g: float | None) -> LabState:
    s = LabState()
    s.E["beaker_2"] = LabObject(id="beaker_2", kind="beaker", capacity_ml=250.0, liquid_mass_g=sample_g, pose=[-0.17, -0.06, 0.085, 1, 0, 0, 0], confidence=1.0)
    s.E["rod"] = LabObject(id="rod", kind="rod", pose=[0.22, -0.12, 0.17, 1, 0, 0, 0], confidence=1.0)
    return s


def _grasp(obj: str, force: float | None, state: LabState):
    args = {"object": obj} if force is None else {"object": obj, "force_n": force}
    return check({"action": "grasp", "args": args}, GateContext(state, SHEET, LIMITS))


def test_the_filled_sample_beaker_is_refused_below_the_force_its_tilt_needs_and_allowed_just_above():
    state = _state(240.0)  # 302 g believed
    need = grip_force_needed_n(302.0, "beaker", 0.095, GRIPPER)
    assert need == pytest.approx(0.302 * 9.81 * 0.0375 / (2 * 0.004), rel=1e-6)  # its turn about the pinch axis
    v = _grasp("beaker_2", round(need - 0.1, 1), state)
    assert (v.allowed, v.code, v.field) == (False, "phys.grasp_load", "args.force_n")
    assert f"{need:.1f} N" in v.message and "force_n >=" in v.remedy
    assert _grasp("beaker_2", round(need + 0.1, 1), state).allowed


def test_a_grasp_without_a_force_is_weighed_at_the_grippers_default():
    assert GRIPPER["default_force_n"] == 20.0
    assert _grasp("beaker_2", None, _state(240.0)).allowed  # 13.9 N needed, 20 N by default
    v = _grasp("beaker_2", None, _state(None))  # unknown contents: the agent assumes it full (312 g)
    assert v.allowed and grip_force_needed_n(312.0, "beaker", 0.095, GRIPPER) < 20.0


def test_a_tool_is_weighed_hanging_not_tilted():
    assert grip_force_needed_n(12.0, "rod", 0.18, GRIPPER) == pytest.approx(0.012 * 9.81 * 1.5 / 1.6)
    assert _grasp("rod", 0.2, _state(50.0)).allowed


def test_too_heavy_for_the_gripper_says_so():
    heavy = {**SHEET, "beaker_2": {**SHEET["beaker_2"], "mass_g": 2000.0}}
    v = check({"action": "grasp", "args": {"object": "beaker_2", "force_n": 70.0}}, GateContext(_state(240.0), heavy, LIMITS))
    assert (v.allowed, v.code) == (False, "phys.grasp_load") and "too heavy" in v.remedy


def test_the_planners_force_passes_the_gate_with_its_margin():
    for grams in (0.0, 50.0, 120.0, 240.0):
        force = planned_grip_force_n(62.0 + grams, "beaker", 0.095, GRIPPER)
        assert _grasp("beaker_2", force, _state(grams)).allowed
        assert force >= min(2.0 * grip_force_needed_n(62.0 + grams, "beaker", 0.095, GRIPPER), GRIPPER["max_force_n"]) - 0.05
