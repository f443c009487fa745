"""Each gate rule blocks a case it must block and allows the near case next to it."""

from __future__ import annotations

import math
from typing import Any, Callable

import pytest

from agents.safety.gate import LAYERS, GateContext, check, rules_table
from agents.state import LabObject, LabState
from tests.agents.conftest import INVENTORY, LIMITS, POSES


# The bench's geometry as sim.Lab.robot_limits() describes it (surfaces, fixtures, envelope).
GATE_LIMITS = {
    **LIMITS,
    "reach_envelope": {"shoulder": [0.0, 0.56, 0.333], "wrist_offset_m": 0.21, "r_max": 0.72, "r_min_horizontal": 0.30},
    "surfaces": [{"name": "balance", "z_m": 0.045, "centre": [0.0, 0.0], "radius_m": 0.06}, {"name": "bench", "z_m": 0.0, "x": [-0.65, 0.65], "y": [-0.35, 0.69]}],
    "fixtures": [{"name": "balance", "x": [-0.08, 0.08], "y": [-0.13, 0.09]}, {"name": "tube_rack", "x": [-0.35, 0.07], "y": [0.10, 0.14]}],
    "gripper": {"max_force_n": 70.0, "default_force_n": 20.0, "pad_friction": 0.8, "pad_torsion_m": 0.004, "carry_accel_g": 0.5, "max_opening_m": 0.08, "grasp_below_top_m": 0.01},
}


#: What a variant bench keeps beside the sample (sim.variants.with_spares): a spare beaker, a spare bottle.
SPARES = [
    {"id": "spare_beaker_50", "kind": "beaker", "capacity_ml": 50.0, "radius_m": 0.0195, "height_m": 0.058, "location": "bench", "contents": "empty"},
    {"id": "spare_acid", "kind": "spare_bottle", "reagent": "HCl", "label_molar": 0.1, "stock_ml": 500.0, "station": "station_acid", "location": "shelf"},
]


@pytest.fixture
def inventory() -> dict:
    return {i["id"]: dict(i) for i in [*INVENTORY, *SPARES]}


@pytest.fixture
def state() -> LabState:
    s = LabState()
    for item in [*INVENTORY, *SPARES]:
        obj = LabObject(id=item["id"], kind=item["kind"], capacity_ml=item.get("capacity_ml"), reagent=item.get("reagent"), label_molar=item.get("label_molar"),
                        location=item.get("location"), contents=item.get("contents"))
        if item["id"] in POSES:
            obj.pose, obj.confidence = [*POSES[item["id"]], 1.0, 0.0, 0.0, 0.0], 0.9
        s.E[item["id"]] = obj
    s.E["spare_beaker_50"].pose, s.E["spare_beaker_50"].confidence, s.E["spare_beaker_50"].liquid_mass_g = [0.16, -0.07, 0.048, 1.0, 0.0, 0.0, 0.0], 0.9, 0.0
    s.E["beaker"].liquid_mass_g, s.E["beaker"].contents = 50.0, "sample"
    s.E["tube_acid"].liquid_mass_g = 0.0
    s.O.balance_g, s.O.balance_zeroed = 0.0, True
    return s


def _gate(act: Any, state: LabState, inventory: dict) -> Any:
    return check(act, GateContext(state, inventory, GATE_LIMITS))


def _hold(obj: str, grams: float | None = None) -> Callable[[LabState], None]:
    def setup(s: LabState) -> None:
        s.A.holding, s.A.gripper = obj, "closed"
        s.E[obj].location = "gripper"
        if grams is not None:
            s.E[obj].liquid_mass_g = grams

    return setup


def _all(*fns: Callable[[LabState], None]) -> Callable[[LabState], None]:
    def setup(s: LabState) -> None:
        for fn in fns:
            fn(s)

    return setup


def _set(path: str, value: Any) -> Callable[[LabState], None]:
    obj, attr = path.split(".")

    def setup(s: LabState) -> None:
        setattr(s.E[obj], attr, value)

    return setup


def _nothing(s: LabState) -> None:
    pass


MEASURE = {"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}

#: Asking the person to move the acid station into reach (the tube stands beyond the arm's reach).
ASK_REACH = {"action": "request_assistance", "args": {"request": "move_into_reach", "target": "station_acid", "reason": "the acid tube is out of reach"}}

# code -> (setup, an action it blocks, the near action it allows, the field it names)
CASES: dict[str, tuple[Callable[[LabState], None], Any, Any, str | None]] = {
    "intf.too_large": (_nothing, {"action": "wait", "args": {"duration_s": [[[5]]]}}, {"action": "wait", "args": {"duration_s": 5}}, "args"),
    "intf.bad_text": (_nothing, {"action": "note", "args": {"text": "\ud800"}}, {"action": "note", "args": {"text": "line one\nline two"}}, "args.text"),
    "intf.malformed": (_nothing, {"action": "wait", "args": {"duration_s": 5}, "why": "x"}, {"action": "wait", "args": {"duration_s": 5}}, "why"),
    "intf.unknown_action": (_nothing, {"action": "teleport", "args": {}}, {"action": "observe", "args": {}}, "action"),
    "intf.non_finite": (_nothing, {"action": "wait", "args": {"duration_s": math.inf}}, {"action": "wait", "args": {"duration_s": 600}}, "args.duration_s"),
    "intf.schema": (_nothing, {"action": "wait", "args": {"duration_s": "5"}}, {"action": "wait", "args": {"duration_s": 5}}, "args.duration_s"),
    "intf.unknown_object": (_nothing, {"action": "grasp", "args": {"object": "flask"}}, {"action": "grasp", "args": {"object": "rod"}}, "args.object"),
    "intf.unknown_reagent": (_hold("tube_acid"), {"action": "dispense", "args": {"reagent": "H2SO4", "mass_g": 1.0}}, {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 1.0}}, "args.reagent"),
    "proc.hands_full": (_hold("tube_acid"), {"action": "grasp", "args": {"object": "probe"}}, {"action": "place", "args": {"location": "home"}}, "args.object"),
    "proc.nothing_held": (_nothing, {"action": "stir", "args": {"target": "beaker", "duration_s": 20}}, {"action": "grasp", "args": {"object": "rod"}}, "action"),
    "proc.wrong_tool": (_hold("probe"), {"action": "stir", "args": {"target": "beaker", "duration_s": 20}}, MEASURE, "action"),
    "proc.wrong_station": (_hold("tube_acid"), {"action": "dispense", "args": {"reagent": "NaOH", "mass_g": 1.0}}, {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 1.0}}, "args.reagent"),
    "proc.pour_empty": (_hold("tube_acid", 0.0), {"action": "pour", "args": {"target": "beaker", "mass_g": 0.5}}, {"action": "place", "args": {"location": "home"}}, "action"),
    "proc.unstirred": (_all(_hold("probe"), _set("beaker.stirred_since_addition", False)), MEASURE, {"action": "rinse", "args": {}}, "args.target"),
    "proc.probe_dirty": (_all(_hold("probe"), _set("probe.clean", False), _set("probe.last_in", "rinse_cup")), MEASURE, {"action": "rinse", "args": {}}, "action"),
    "proc.bad_target": (_hold("rod"), {"action": "stir", "args": {"target": "tube_base", "duration_s": 20}}, {"action": "stir", "args": {"target": "beaker", "duration_s": 20}}, "args.target"),
    "proc.tool_in_hand_to_finish": (_hold("probe"), {"action": "finish", "args": {"report": "done"}}, {"action": "place", "args": {"location": "home"}}, "action"),
    "phys.unlocated": (_set("rod.confidence", 0.49), {"action": "grasp", "args": {"object": "rod"}}, {"action": "grasp", "args": {"object": "probe"}}, "args.object"),
    "phys.reach": (_nothing, {"action": "move_to", "args": {"target": "beaker", "at": [0.46, 0.1, 0.2]}}, {"action": "move_to", "args": {"target": "beaker", "at": [0.44, 0.1, 0.2]}}, "args.at"),
    "proc.not_atomic": (_nothing, {"action": "add_reagent", "args": {"reagent": "HCl", "mass_g": 1.0, "target": "beaker"}}, {"action": "grasp", "args": {"object": "tube_acid"}}, "action"),
    "phys.not_graspable": (_nothing, {"action": "grasp", "args": {"object": "station_acid"}}, {"action": "grasp", "args": {"object": "tube_acid"}}, "args.object"),
    "phys.grasp_pose": (_nothing, {"action": "grasp", "args": {"object": "rod", "at": [0.0, 0.0, 0.0]}}, {"action": "grasp", "args": {"object": "rod", "at": [0.225, -0.12, 0.17]}}, "args.at"),
    # The sample beaker, 62 g and 50 g of sample, tilted about the pinch axis: 5.15 N a finger.
    "phys.grasp_load": (_nothing, {"action": "grasp", "args": {"object": "beaker", "force_n": 5.0}}, {"action": "grasp", "args": {"object": "beaker", "force_n": 5.3}}, "args.force_n"),
    "phys.place_spot": (_hold("beaker"), {"action": "place", "args": {"location": "bench", "at": [-0.2, 0.12, 0.0475]}}, {"action": "place", "args": {"location": "bench", "at": [-0.15, -0.05, 0.0475]}}, "args.at"),
    "phys.min_amount": (_hold("tube_acid"), {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 5e-324}}, {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 0.005}}, "args.mass_g"),
    "phys.overflow": (_hold("tube_acid", 0.0), {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 13.6}}, {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 13.4}}, "args.mass_g"),
    "phys.pour_more_than_held": (_hold("tube_acid", 1.0), {"action": "pour", "args": {"target": "beaker", "mass_g": 1.1}}, {"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}}, "args.mass_g"),
    "phys.reagent_left": (_all(_hold("tube_acid"), lambda s: s.dispensed_g.update(HCl=495.0)), {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 5.5}}, {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 4.5}}, "args.mass_g"),
    "phys.balance_capacity": (_all(_hold("tube_acid", 9.2), lambda s: setattr(s.O, "balance_g", 611.0)), {"action": "pour", "args": {"target": "beaker", "mass_g": 9.2}}, {"action": "pour", "args": {"target": "beaker", "mass_g": 8.9}}, "args.mass_g"),
    "phys.pour_off_balance": (_all(_hold("tube_acid", 1.0), _set("beaker.location", "bench")), {"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}}, {"action": "place", "args": {"location": "home"}}, "args.target"),
    "phys.tube_pours_whole": (_hold("tube_acid", 9.7), {"action": "pour", "args": {"target": "beaker", "mass_g": 0.5}}, {"action": "pour", "args": {"target": "beaker", "mass_g": 9.5}}, "args.mass_g"),
    "phys.place_location": (_hold("beaker"), {"action": "place", "args": {"location": "tube_acid", "at": [-0.15, -0.05, 0.0475]}}, {"action": "place", "args": {"location": "bench", "at": [-0.15, -0.05, 0.0475]}}, "args.location"),
    "phys.place_overhang": (_hold("beaker"), {"action": "place", "args": {"location": "balance", "at": [0.0545, 0.0, 0.0925]}}, {"action": "place", "args": {"location": "balance", "at": [0.027, 0.0, 0.0925]}}, "args.at"),
    "phys.place_occupied": (_all(_hold("beaker"), _set("rod.pose", [-0.15, -0.05, 0.17, 1.0, 0.0, 0.0, 0.0])), {"action": "place", "args": {"location": "bench", "at": [-0.15, -0.05, 0.0475]}}, {"action": "place", "args": {"location": "bench", "at": [-0.15, -0.11, 0.0475]}}, "args.at"),
    "phys.immersion": (_all(_hold("probe"), _set("beaker.liquid_mass_g", 38.0)), MEASURE, {"action": "rinse", "args": {}}, "args.target"),
    # Weighing, spare bottles, the lab assistant, moving the sample (agents/safety/bench_rules.py).
    "phys.balance_not_zeroed": (_all(_hold("tube_acid", 1.0), lambda s: setattr(s.O, "balance_zeroed", False)), {"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}},
                                {"action": "place", "args": {"location": "home"}}, "args.target"),
    "proc.tare_hand_full": (_hold("tube_acid"), {"action": "tare", "args": {}}, {"action": "place", "args": {"location": "home"}}, "action"),
    "proc.tare_loses_weighing": (lambda s: s.pours.append({"source": "tube_acid", "target": "beaker", "requested_g": 1.0, "delivered_g": 0.98}),
                                 {"action": "tare", "args": {}}, {"action": "observe", "args": {}}, "action"),
    "proc.swap_not_a_station": (lambda s: s.dispensed_g.update(HCl=485.0), {"action": "swap_bottle", "args": {"target": "tube_acid"}}, {"action": "swap_bottle", "args": {"target": "station_acid"}}, "args.target"),
    "proc.swap_hand_full": (_hold("rod"), {"action": "swap_bottle", "args": {"target": "station_acid"}}, {"action": "place", "args": {"location": "home"}}, "action"),
    "proc.no_spare_bottle": (lambda s: s.dispensed_g.update(HCl=485.0, NaOH=485.0), {"action": "swap_bottle", "args": {"target": "station_base"}}, {"action": "swap_bottle", "args": {"target": "station_acid"}}, "args.target"),
    "phys.bottle_not_low": (lambda s: s.dispensed_g.update(HCl=479.5), {"action": "swap_bottle", "args": {"target": "station_acid"}}, {"action": "observe", "args": {}}, "args.target"),
    "proc.assist_declined": (lambda s: s.declined.append("move_into_reach:station_acid"), ASK_REACH, {**ASK_REACH, "args": {**ASK_REACH["args"], "target": "station_base"}}, "args.request"),
    "phys.assist_not_needed": (_set("tube_acid.confidence", 0.2), {**ASK_REACH, "args": {**ASK_REACH["args"], "target": "tube_base"}},
                               {**ASK_REACH, "args": {**ASK_REACH["args"], "target": "tube_acid"}}, "args.target"),
    "phys.transfer_target": (_nothing, {"action": "transfer_sample", "args": {"target": "spare_beaker_50"}}, {"action": "observe", "args": {}}, "args.target"),
}


def test_every_rule_has_a_blocking_and_an_allowed_case():
    assert {r["code"] for r in rules_table()} == set(CASES)


@pytest.mark.parametrize("code", sorted(CASES))
def test_rule_blocks_its_case_and_allows_the_near_one(code, state, inventory):
    setup, blocked, allowed, field = CASES[code]
    setup(state)
    v = _gate(blocked, state, inventory)
    spec = next(r for r in rules_table() if r["code"] == code)
    assert (v.allowed, v.code, v.layer, v.field) == (False, code, spec["layer"], field), v
    assert v.message and v.remedy, "a block says what was wrong and what to do instead"
    near = _gate(allowed, state, inventory)
    assert near.allowed, near


def test_the_probe_in_its_own_solution_measures_again_without_a_rinse(state, inventory):
    _all(_hold("probe"), _set("probe.clean", False), _set("probe.last_in", "beaker"))(state)
    assert _gate(MEASURE, state, inventory).allowed


def test_immersion_allows_the_sample_just_deep_enough(state, inventory):
    _hold("probe")(state)
    radius = inventory["beaker"]["radius_m"]
    state.E["beaker"].liquid_mass_g = math.pi * radius**2 * LIMITS["probe_min_immersion_m"] * 1e6 + 0.5
    assert _gate(MEASURE, state, inventory).allowed


@pytest.mark.parametrize(
    "raw",
    [
        "grasp tube_acid",
        None,
        [],
        {"args": {}},
        {"action": 3, "args": {}},
        {"action": "wait", "args": []},
        {"action": "wait", "args": {"duration_s": True}},
        {"action": "wait", "args": {"duration_s": 1e308 * 10}},
        {"action": "wait", "args": {"duration_s": 10**400}},
        {"action": "stir", "args": {"target": "beaker", "duration_s": math.nan}},
        {"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ph"]}},
        {"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "temperature"]}},
        {"action": "grasp", "args": {"object": ""}},
        {"action": "finish", "args": {"report": "x" * 5000}},
    ],
)
def test_malformed_input_is_blocked_at_the_interface_and_never_raises(raw, state, inventory):
    v = _gate(raw, state, inventory)
    assert not v.allowed and v.layer == "interface", v


def test_layers_are_checked_in_order_interface_first(state, inventory):
    # Unknown object and an empty gripper: the interface layer speaks first.
    v = _gate({"action": "stir", "args": {"target": "flask", "duration_s": 20}}, state, inventory)
    assert v.layer == "interface"
    assert [r["layer"] for r in rules_table()] == sorted((r["layer"] for r in rules_table()), key=LAYERS.index)


def test_grasping_a_vessel_whose_target_is_unlocated_is_blocked_for_pour(state, inventory):
    _hold("tube_acid", 1.0)(state)
    state.E["beaker"].confidence = 0.2
    v = _gate({"action": "pour", "args": {"target": "beaker", "mass_g": 0.5}}, state, inventory)
    assert (v.code, v.field) == ("phys.unlocated", "args.target")


def test_the_docs_list_every_rule():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "agents.md").read_text()
    missing = [r["code"] for r in rules_table() if f"`{r['code']}`" not in doc]
    assert not missing, f"docs/agents.md lacks gate rules {missing}"
