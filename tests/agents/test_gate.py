"""Each gate rule blocks a case it must block and allows the near case next to it."""

from __future__ import annotations

import math

import pytest

from agents.gate import GateContext, check, rules_table
from tests.agents.conftest import LIMITS


def _gate(act, state, inventory):
    return check(act, GateContext(state, inventory, LIMITS))


def _hold(state, obj, grams=None):
    state.A.holding = obj
    state.A.gripper = "closed"
    if grams is not None:
        state.E[obj].liquid_mass_g = grams
    return state


def test_gate_allows_a_well_formed_located_grasp(state, inventory):
    v = _gate({"action": "grasp", "args": {"object": "tube_acid", "at": [-0.2, 0.12, 0.09]}}, state, inventory)
    assert v.allowed, v


@pytest.mark.parametrize(
    ("act", "code", "field"),
    [
        ("grasp tube_acid", "intf.malformed", None),
        ({"action": "teleport", "args": {}}, "intf.unknown_action", "action"),
        ({"action": "stir", "args": {"target": "beaker", "duration_s": "20"}}, "intf.schema", "args.duration_s"),
        ({"action": "stir", "args": {"target": "beaker", "duration_s": 20, "speed": 3}}, "intf.schema", "args"),
        ({"action": "stir", "args": {"target": "beaker", "duration_s": math.nan}}, "intf.non_finite", "args.duration_s"),
        ({"action": "grasp", "args": {"object": "flask"}}, "intf.unknown_object", "args.object"),
        ({"action": "dispense", "args": {"reagent": "H2SO4", "mass_g": 1.0}}, "intf.unknown_reagent", "args.reagent"),
    ],
)
def test_interface_layer_blocks_malformed_calls(state, inventory, act, code, field):
    v = _gate(act, state, inventory)
    assert not v.allowed and v.layer == "interface" and v.code == code and v.field == field, v
    assert v.remedy


def test_grasping_the_probe_while_holding_a_tube_is_blocked(state, inventory):
    v = _gate({"action": "grasp", "args": {"object": "probe"}}, _hold(state, "tube_acid"), inventory)
    assert (v.layer, v.code) == ("procedural", "proc.hands_full")


def test_measuring_an_unstirred_solution_is_blocked_and_allowed_after_stirring(state, inventory):
    _hold(state, "probe")
    state.E["beaker"].stirred_since_addition = False
    act = {"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}
    assert _gate(act, state, inventory).code == "proc.unstirred"
    state.E["beaker"].stirred_since_addition = True
    assert _gate(act, state, inventory).allowed


def test_pouring_from_an_empty_tube_is_blocked(state, inventory):
    act = {"action": "pour", "args": {"target": "beaker", "mass_g": 0.5}}
    assert _gate(act, _hold(state, "tube_acid", 0.0), inventory).code == "proc.pour_empty"
    assert _gate(act, _hold(state, "tube_acid", 0.5), inventory).allowed


def test_dispensing_into_another_reagents_tube_is_blocked(state, inventory):
    v = _gate({"action": "dispense", "args": {"reagent": "NaOH", "mass_g": 1.0}}, _hold(state, "tube_acid"), inventory)
    assert v.code == "proc.wrong_station"


def test_overflowing_the_tube_is_blocked_just_above_ninety_percent(state, inventory):
    _hold(state, "tube_acid", 0.0)
    assert _gate({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 13.6}}, state, inventory).code == "phys.overflow"
    assert _gate({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 13.4}}, state, inventory).allowed


def test_target_out_of_reach_is_blocked(state, inventory):
    v = _gate({"action": "grasp", "args": {"object": "tube_acid", "at": [0.9, 0.12, 0.09]}}, state, inventory)
    assert (v.layer, v.code, v.field) == ("physical", "phys.reach", "args.at")


def test_grasping_an_object_the_observer_has_not_located_is_blocked(state, inventory):
    state.E["rod"].confidence = 0.3
    assert _gate({"action": "grasp", "args": {"object": "rod"}}, state, inventory).code == "phys.unlocated"


def test_measuring_with_too_little_liquid_for_the_probe_is_blocked(state, inventory):
    _hold(state, "probe")
    act = {"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}
    state.E["beaker"].liquid_mass_g = 30.0  # ~0.9 cm deep in a 6.5 cm beaker
    assert _gate(act, state, inventory).code == "phys.immersion"
    state.E["beaker"].liquid_mass_g = 50.0  # ~1.5 cm
    assert _gate(act, state, inventory).allowed


def test_every_rule_is_listed_with_its_layer():
    layers = {r["layer"] for r in rules_table()}
    assert layers == {"interface", "procedural", "physical"}
