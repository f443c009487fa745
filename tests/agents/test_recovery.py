"""A block is information: the planner replans from the verdict's code to a way round it, never
the same blocked action again, and stops (a failure, with why) only when no way exists here."""

from __future__ import annotations

from typing import Any

import pytest

from agents.goals import Goal
from agents.methods import get_method
from agents.policies.operator import OperatorContext
from agents.policies.planner import PlannerPolicy
from agents.policies.planner.recovery import same_action
from agents.skills.labskill import ALL_SKILLS, expand
from agents.state import LabObject, LabState, Reading
from tests.agents.conftest import INVENTORY, LIMITS, POSES

BENCH_LIMITS = {**LIMITS, "surfaces": [{"name": "balance", "z_m": 0.045, "centre": [0.0, 0.0], "radius_m": 0.06}, {"name": "bench", "z_m": 0.0, "x": [-0.65, 0.65], "y": [-0.35, 0.69]}],
                "fixtures": [{"name": "balance", "x": [-0.08, 0.08], "y": [-0.13, 0.09]}, {"name": "tube_rack", "x": [-0.35, 0.07], "y": [0.10, 0.14]}],
                "reach_envelope": {"shoulder": [0.0, 0.56, 0.333], "wrist_offset_m": 0.21, "r_max": 0.72, "r_min_horizontal": 0.30}}
SPARES = [
    {"id": "spare_beaker_400", "kind": "beaker", "capacity_ml": 400.0, "radius_m": 0.038, "height_m": 0.11, "location": "bench", "contents": "empty"},
    {"id": "spare_beaker_50", "kind": "beaker", "capacity_ml": 50.0, "radius_m": 0.0195, "height_m": 0.058, "location": "bench", "contents": "empty"},
    {"id": "spare_acid", "kind": "spare_bottle", "reagent": "HCl", "label_molar": 0.1, "stock_ml": 500.0, "station": "station_acid", "location": "shelf"},
    {"id": "station_water", "kind": "station", "reagent": "water", "label_molar": None, "stock_ml": 500.0, "tube": "tube_water"},
    {"id": "tube_water", "kind": "tube", "capacity_ml": 15.0, "radius_m": 0.008, "height_m": 0.1, "reagent": "water", "location": "rack"},
]
SPARE_POSES = {"spare_beaker_400": [0.135, 0.05, 0.1], "spare_beaker_50": [0.16, -0.07, 0.048], "tube_water": [-0.32, 0.12, 0.09]}


def _bench(*, spares: bool = True, sample_g: float = 50.0, capacity_ml: float = 250.0, task: str = "ph") -> tuple[dict[str, Any], LabState]:
    items = [dict(i) for i in INVENTORY] + ([dict(i) for i in SPARES] if spares else [])
    inventory = {i["id"]: i for i in items}
    inventory["beaker"].update(capacity_ml=capacity_ml, contents="sample" if task != "pour" else "empty")
    state = LabState()
    for item in items:
        obj = LabObject(id=item["id"], kind=item["kind"], capacity_ml=item.get("capacity_ml"), reagent=item.get("reagent"), label_molar=item.get("label_molar"),
                        location=item.get("location"), contents=item.get("contents"), liquid_mass_g=0.0 if item["kind"] in ("tube", "beaker") else None)
        pose = POSES.get(item["id"]) or SPARE_POSES.get(item["id"])
        if pose is not None:
            obj.pose, obj.confidence = [*pose, 1.0, 0.0, 0.0, 0.0], 0.9
        state.E[item["id"]] = obj
    state.E["beaker"].liquid_mass_g = sample_g if task != "pour" else 0.0
    state.O.balance_g, state.O.balance_zeroed = 0.0, True
    return inventory, state


def _ctx(inventory: dict[str, Any], state: LabState, goal: Goal, exc: dict[str, Any] | None = None, **kw: Any) -> OperatorContext:
    return OperatorContext(goal=goal, state=state, inventory=inventory, skills=list(ALL_SKILLS.values()), last_exception=exc, limits=BENCH_LIMITS, lab_id="lab-1", **kw)


def _planner(method: str = "inner", goal: Goal = Goal(task="ph", target_ph=5.0)) -> PlannerPolicy:
    p = PlannerPolicy()
    p.reset(goal, get_method(method))
    return p


def _blocked(policy: PlannerPolicy, act: dict[str, Any], code: str, **exc: Any) -> dict[str, Any]:
    """As the trial loop would have it: the policy proposed ``act`` and the gate refused it."""
    policy.last_proposed = act
    return {"source": "gate", "code": code, "layer": "physical", "message": exc.get("message", code), "remedy": exc.get("remedy", ""), **exc}


def _plan(first: Any, policy: PlannerPolicy) -> list[dict[str, Any]]:
    return [first.action, *(a for _, a in policy.queue)]


def test_an_empty_bottle_is_replaced_by_the_spare_then_the_dose_goes_on() -> None:
    inventory, state = _bench()
    state.A.holding, state.E["tube_acid"].location = "tube_acid", "gripper"
    state.readings.append(Reading(ph=7.3, ec_us_cm=220.0, after_additions=0))
    policy = _planner()
    dispense = {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 3.7}}
    first = policy.propose(_ctx(inventory, state, policy.goal, _blocked(policy, dispense, "phys.reagent_left")))
    assert first.action == {"action": "place", "args": {"location": "home"}} and first.recovery == {"for": "phys.reagent_left", "name": "spare_bottle"}
    assert policy.queue[0][1] == {"action": "swap_bottle", "args": {"target": "station_acid"}}


def test_without_a_spare_the_person_is_asked_for_a_new_bottle() -> None:
    inventory, state = _bench(spares=False)
    state.readings.append(Reading(ph=7.3, ec_us_cm=220.0, after_additions=0))
    policy = _planner()
    first = policy.propose(_ctx(inventory, state, policy.goal, _blocked(policy, {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 3.7}}, "phys.reagent_left")))
    assert first.action["action"] == "request_assistance" and first.action["args"]["request"] == "replace_bottle"
    assert first.action["args"]["target"] == "station_acid" and len(first.action["args"]["reason"]) >= 8


def test_a_way_that_fails_moves_on_to_the_next_and_without_one_the_trial_stops_with_why() -> None:
    inventory, state = _bench()
    state.E["tube_acid"].confidence = 0.1
    state.readings.append(Reading(ph=7.3, ec_us_cm=220.0, after_additions=0))
    policy = _planner()
    grasp = {"action": "grasp", "args": {"object": "tube_acid"}}
    first = policy.propose(_ctx(inventory, state, policy.goal, _blocked(policy, grasp, "phys.unlocated")))
    assert first.action["action"] == "observe"
    # The tube is still not located: the grasp comes up again, and the next way is taken instead.
    ask = policy.propose(_ctx(inventory, state, policy.goal))
    assert ask.action["action"] == "request_assistance" and ask.recovery == {"for": "phys.unlocated", "name": "ask_to_move_into_reach"}
    # Nobody can help (--assistant never): no way round is left on this bench.
    stop = policy.propose(_ctx(inventory, state, policy.goal, {"source": "dispatch", "code": "assist.cannot", "message": "nobody at the bench"}))
    assert stop.action["action"] == "finish"
    assert "no way round phys.unlocated on this bench" in stop.action["args"]["report"] and "observe, ask_to_move_into_reach" in stop.action["args"]["report"]


def test_the_blocked_action_is_never_proposed_again_unchanged() -> None:
    inventory, state = _bench()
    policy = _planner()
    # A rule nobody wrote a way round for: the task replans, and its next proposal is the same
    # measure; the planner stops rather than walk into the same block.
    measure = {"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}
    state.A.holding, state.E["probe"].location = "probe", "gripper"
    prop = policy.propose(_ctx(inventory, state, policy.goal, _blocked(policy, measure, "phys.some_new_rule")))
    assert not same_action(prop.action, measure)


def test_a_vetoed_dose_comes_back_as_the_amount_the_person_allowed() -> None:
    inventory, state = _bench()
    state.readings.append(Reading(ph=7.3, ec_us_cm=220.0, after_additions=0))
    policy = _planner()
    first = policy.propose(_ctx(inventory, state, policy.goal))
    dispense = next(a for a in _plan(first, policy) if a["action"] == "dispense")
    veto = {"source": "human", "code": "human.veto", "layer": "human", "message": "no more than 0.2 g of acid at once", "remedy": "propose something else"}
    policy.last_proposed = dispense
    again = policy.propose(_ctx(inventory, state, policy.goal, veto))
    plan = _plan(again, policy)
    assert not any(same_action(a, dispense) for a in plan)
    assert next(a for a in plan if a["action"] == "dispense")["args"]["mass_g"] == pytest.approx(0.2)


def test_a_veto_with_no_amount_halves_the_dose() -> None:
    inventory, state = _bench()
    state.readings.append(Reading(ph=7.3, ec_us_cm=220.0, after_additions=0))
    policy = _planner()
    first = policy.propose(_ctx(inventory, state, policy.goal))
    dispense = next(a for a in _plan(first, policy) if a["action"] == "dispense")
    policy.last_proposed = dispense
    again = policy.propose(_ctx(inventory, state, policy.goal, {"source": "human", "code": "human.veto", "message": "too much at once"}))
    assert next(a for a in _plan(again, policy) if a["action"] == "dispense")["args"]["mass_g"] == pytest.approx(dispense["args"]["mass_g"] / 2, abs=1e-3)


def test_a_full_small_beaker_moves_its_sample_into_the_larger_spare() -> None:
    inventory, state = _bench(sample_g=88.0, capacity_ml=100.0)
    inventory["beaker"].update(radius_m=0.025, height_m=0.07)
    state.A.holding, state.E["tube_acid"].location, state.E["tube_acid"].liquid_mass_g = "tube_acid", "gripper", 3.7
    state.readings.append(Reading(ph=7.3, ec_us_cm=220.0, after_additions=0))
    policy = _planner()
    pour = {"action": "pour", "args": {"target": "beaker", "mass_g": 3.7}}
    first = policy.propose(_ctx(inventory, state, policy.goal, _blocked(policy, pour, "phys.overflow")))
    plan = _plan(first, policy)
    assert [a["action"] for a in plan] == ["place", "grasp", "place", "grasp", "place", "tare", "grasp", "pour", "place"]
    assert plan[4] == {"action": "place", "args": {"location": "balance", "at": [0.0, 0.0, 0.1]}}  # the 400 mL beaker onto the pan
    assert plan[7]["args"]["target"] == "spare_beaker_400" and plan[7]["args"]["mass_g"] == 88.0


def test_a_shallow_sample_moves_into_the_narrow_spare_and_without_one_gets_water() -> None:
    for spares, way in ((True, "narrower_vessel"), (False, "add_water")):
        inventory, state = _bench(spares=spares, sample_g=25.0)
        if not spares:
            inventory.update({i["id"]: dict(i) for i in SPARES if i["kind"] in ("station", "tube")})
            for i in SPARES:
                if i["kind"] in ("station", "tube"):
                    state.E[i["id"]] = LabObject(id=i["id"], kind=i["kind"], reagent=i.get("reagent"), location=i.get("location"), liquid_mass_g=0.0,
                                                 pose=[*SPARE_POSES.get(i["id"], [0, 0, 0]), 1.0, 0.0, 0.0, 0.0], confidence=0.9)
        state.A.holding, state.E["probe"].location = "probe", "gripper"
        policy = _planner()
        measure = {"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}
        first = policy.propose(_ctx(inventory, state, policy.goal, _blocked(policy, measure, "phys.immersion")))
        assert first.recovery == {"for": "phys.immersion", "name": way}
        plan = _plan(first, policy)
        if way == "narrower_vessel":
            assert next(a for a in plan if a["action"] == "pour")["args"]["target"] == "spare_beaker_50"
        else:
            assert {a["args"]["reagent"] for a in plan if a["action"] == "dispense"} == {"water"}


def test_an_untared_balance_is_tared_before_the_first_pour() -> None:
    goal = Goal(task="pour", liquid="water", target_mass_g=20.0)
    inventory, state = _bench(task="pour")
    inventory["source_beaker"] = {"id": "source_beaker", "kind": "beaker", "liquid": "water", "location": "bench", "capacity_ml": 250.0, "radius_m": 0.0325, "height_m": 0.095}
    state.E["source_beaker"] = LabObject(id="source_beaker", kind="beaker", pose=[-0.17, -0.06, 0.085, 1, 0, 0, 0], confidence=0.9, location="bench")
    state.O.balance_g, state.O.balance_zeroed = 38.0, False
    policy = _planner(goal=goal)
    first = policy.propose(_ctx(inventory, state, goal))
    assert first.action == {"action": "tare", "args": {}} and first.recovery == {"for": "phys.balance_not_zeroed", "name": "tare"}


def test_a_beaker_off_the_balance_is_put_on_it_and_tared_before_the_pour() -> None:
    goal = Goal(task="pour", liquid="water", target_mass_g=20.0)
    inventory, state = _bench(task="pour")
    state.E["beaker"].location, state.E["beaker"].pose = "bench", [-0.15, -0.14, 0.06, 1.0, 0.0, 0.0, 0.0]
    state.A.holding = "tube_acid"
    policy = _planner(goal=goal)
    pour = {"action": "pour", "args": {"target": "beaker", "mass_g": 20.0}}
    first = policy.propose(_ctx(inventory, state, goal, _blocked(policy, pour, "phys.pour_off_balance")))
    plan = _plan(first, policy)
    assert [a["action"] for a in plan] == ["place", "grasp", "place", "tare"] and plan[2]["args"]["location"] == "balance"


def test_an_ec_above_its_target_is_brought_down_with_water() -> None:
    goal = Goal(task="phec", target_ph=6.0, target_ec_us_cm=300.0)
    inventory, state = _bench(spares=True)
    inventory.update({i["id"]: dict(i) for i in SPARES})
    state.readings = [Reading(ph=6.0, ec_us_cm=500.0, after_additions=0)]
    policy = _planner(goal=goal)
    first = policy.propose(_ctx(inventory, state, goal))
    plan = _plan(first, policy)
    water = next(a for a in plan if a["action"] == "dispense")
    assert water["args"]["reagent"] == "water" and water["args"]["mass_g"] == pytest.approx(12.0)  # one tube's worth, then measure again
    assert first.recovery == {"for": "ec.above_target", "name": "dilute"}


def test_transfer_sample_and_clean_probe_expand_into_gated_atomic_steps() -> None:
    inventory, state = _bench(sample_g=25.0)
    steps = expand({"action": "transfer_sample", "args": {"target": "spare_beaker_50"}}, inventory, state, BENCH_LIMITS)
    assert [s["action"] for s in steps] == ["grasp", "place", "grasp", "place", "tare", "grasp", "pour", "place"]
    assert all("at" in s["args"] for s in steps if s["action"] == "place")
    # The emptied beaker goes where the 50 mL one stood (the grid spot next to it).
    assert abs(steps[-1]["args"]["at"][0] - 0.16) <= 0.015 and abs(steps[-1]["args"]["at"][1] + 0.07) <= 0.015
    state.A.holding = "rod"
    assert [s["action"] for s in expand({"action": "clean_probe", "args": {}}, inventory, state)] == ["place", "grasp", "rinse", "place"]
