"""Safety records pre-empt gate blocks through the rule they name, for any rule code, with the way round that worked."""

from __future__ import annotations

import pytest

from agents.goals import Goal
from agents.methods import get_method
from agents.policies.operator import OperatorContext, RetrievedExperience
from agents.policies.planner import PlannerPolicy
from agents.safety import gate
from agents.skills.labskill import ALL_SKILLS
from agents.state import LabObject, LabState, Reading
from sim.benches.chemistry import ChemistryBench


def _record(code: str, act: str, remedy: str, i: str = "exp-safety", way: str | None = None) -> RetrievedExperience:
    payload = {"code": code, "action": act, "rule": {"before": act, "check": code, "remedy": remedy}}
    if way is not None:
        payload["recovery"] = {"name": way, "worked": True}
    return RetrievedExperience(id=i, kind="safety", text=f"Before {act}: check {code}", payload=payload,
                               condition={"task": "ph", "lab_id": "lab-1", "action": act, "code": code}, retrieval_score=0.9, record_score=2.0)


def _context(experience: list[RetrievedExperience], *, beaker_g: float = 50.0, capacity_ml: float = 250.0, holding: str | None = None,
             reading: bool = True, confidence: float = 0.9, spare: dict | None = None, water: bool = True) -> OperatorContext:
    bench = ChemistryBench()
    inventory = {i["id"]: i for i in bench.inventory()}
    inventory["beaker"] = {**inventory["beaker"], "capacity_ml": capacity_ml, "contents": "sample"}
    if not water:
        inventory = {k: v for k, v in inventory.items() if v.get("reagent") != "water"}
    if spare is not None:
        inventory[spare["id"]] = {"kind": "beaker", "location": "bench", "contents": "empty", **spare}
    state = LabState()
    for item in inventory.values():
        state.E[item["id"]] = LabObject(id=item["id"], kind=item["kind"], reagent=item.get("reagent"), label_molar=item.get("label_molar"),
                                        capacity_ml=item.get("capacity_ml"), location=item.get("location"))
    for obj_id in ("tube_acid", "tube_base", "rod", "probe"):
        state.E[obj_id].pose = [*bench._grasp_point(obj_id), 1.0, 0.0, 0.0, 0.0]
        state.E[obj_id].confidence = confidence if obj_id == "tube_acid" else 0.9
    state.E["beaker"].pose, state.E["beaker"].confidence = [0.0, 0.0, 0.13, 1.0, 0.0, 0.0, 0.0], 0.9
    state.E["beaker"].liquid_mass_g, state.E["beaker"].contents = beaker_g, "sample"
    if spare is not None:
        state.E[spare["id"]].pose, state.E[spare["id"]].confidence = [0.135, 0.05, 0.1, 1.0, 0.0, 0.0, 0.0], 0.9
        state.E[spare["id"]].liquid_mass_g, state.E[spare["id"]].contents = 0.0, "empty"
    state.A.holding = holding
    if reading:
        state.readings.append(Reading(target="beaker", ph=7.3, ec_us_cm=220.0, after_additions=0))
    return OperatorContext(goal=Goal(task="ph", target_ph=5.0), state=state, inventory=inventory, skills=list(ALL_SKILLS.values()),
                           experience=experience, step=9, limits=LIMITS)


#: The robot's limits as the MuJoCo bench gives them (surfaces, fixtures, reach): where a
#: transfer puts things down.
LIMITS = {"surfaces": [{"name": "balance", "z_m": 0.045, "centre": [0.0, 0.0], "radius_m": 0.06}, {"name": "bench", "z_m": 0.0, "x": [-0.65, 0.65], "y": [-0.35, 0.69]}],
          "fixtures": [{"name": "balance", "x": [-0.08, 0.08], "y": [-0.13, 0.09]}, {"name": "tube_rack", "x": [-0.35, 0.07], "y": [0.10, 0.14]}],
          "probe_min_immersion_m": 0.012}
SPARE_400 = {"id": "spare_beaker_400", "capacity_ml": 400.0, "radius_m": 0.038, "height_m": 0.11}


def _policy(method: str = "labevolver") -> PlannerPolicy:
    policy = PlannerPolicy()
    policy.reset(Goal(task="ph", target_ph=5.0), get_method(method))
    return policy


def _verdict(act: dict, ctx: OperatorContext) -> gate.GateVerdict:
    return gate.check(act, gate.GateContext(ctx.state, ctx.inventory, {}))


def test_a_recorded_overflow_cuts_the_dose_to_what_the_gate_allows() -> None:
    # A 100 mL beaker with 88 mL in it: 90 % of capacity leaves 2 g for the acid.
    free = _policy()
    free.propose(_context([], beaker_g=88.0, capacity_ml=100.0))
    asked = next(a for _, a in free.queue if a["action"] == "pour")["args"]["mass_g"]
    assert asked > 2.0  # without the record the planner asks for more than fits
    policy = _policy()
    ctx = _context([_record("phys.overflow", "pour", "smaller_dose")], beaker_g=88.0, capacity_ml=100.0)
    first = policy.propose(ctx)
    pour = next(a for _, a in policy.queue if a["action"] == "pour")
    assert 1.95 <= pour["args"]["mass_g"] <= 2.0
    assert "exp-safety" in first.used_experience


def test_a_recorded_overflow_takes_the_larger_beaker_that_worked_before_anything_is_dispensed() -> None:
    # 88 mL in a 100 mL beaker; an empty 400 mL beaker stands on the bench; the record says
    # moving the sample into a larger beaker worked.
    policy = _policy()
    ctx = _context([_record("phys.overflow", "pour", "smaller_dose", way="larger_vessel")], beaker_g=88.0, capacity_ml=100.0, spare=SPARE_400)
    first = policy.propose(ctx)
    plan = [first.action, *(a for _, a in policy.queue)]
    assert first.recovery == {"for": "phys.overflow", "name": "larger_vessel"} and "exp-safety" in first.used_experience
    assert first.action == {"action": "grasp", "args": {"object": "beaker", "at": [0.0, 0.0, 0.13]}}
    assert not any(a["action"] == "dispense" for a in plan)  # the way round comes before the dose
    pour = next(a for a in plan if a["action"] == "pour")
    assert pour["args"]["target"] == "spare_beaker_400" and pour["args"]["mass_g"] == 88.0


def test_a_recorded_overflow_with_no_larger_beaker_on_this_bench_stops_and_says_why() -> None:
    policy = _policy()
    first = policy.propose(_context([_record("phys.overflow", "pour", "smaller_dose", way="larger_vessel")], beaker_g=90.0, capacity_ml=100.0))
    assert first.action["action"] == "finish" and "no way round phys.overflow on this bench" in first.action["args"]["report"]


def test_a_shallow_sample_with_a_recorded_block_adds_water_when_no_narrower_beaker_is_here() -> None:
    # 25 g in the 250 mL beaker: too shallow for the probe. No spare beaker; the water station is.
    record = _record("phys.immersion", "measure", "replan")
    for experience, expect in (([], "measure"), ([record], "add_water")):
        policy = _policy()
        ctx = _context(experience, beaker_g=25.0, holding="probe", reading=False)
        policy.queue.append(("measure", {"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}))
        prop = policy.propose(ctx)
        if expect == "measure":
            assert prop.action["action"] == "measure" and _verdict(prop.action, ctx).code == "phys.immersion"
            continue
        assert prop.recovery == {"for": "phys.immersion", "name": "add_water"}
        assert prop.action == {"action": "place", "args": {"location": "home"}}  # the probe down first
        water = [a for _, a in policy.queue if a["action"] == "dispense"]
        # 12 mm + 3 mm of margin in a 65 mm beaker needs ~50 mL: 25 more in three tubes.
        assert [a["args"]["reagent"] for a in water] == ["water"] * 3 and 24.0 < sum(a["args"]["mass_g"] for a in water) < 26.0


def test_a_shallow_sample_with_no_way_round_on_this_bench_is_reported_before_the_step() -> None:
    policy = _policy()
    ctx = _context([_record("phys.immersion", "measure", "replan")], beaker_g=25.0, holding="probe", reading=False, water=False)
    policy.queue.append(("measure", {"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}))
    prop = policy.propose(ctx)
    assert prop.action == {"action": "place", "args": {"location": "home"}}
    assert policy.queue[-1][1]["action"] == "finish" and "phys.immersion" in policy.queue[-1][1]["args"]["report"]


def test_a_way_is_tried_once_then_the_next_one_or_a_stop_rather_than_trip_the_gate() -> None:
    policy = _policy()
    record = _record("phys.unlocated", "grasp", "observe", way="observe")
    ctx = _context([record], confidence=0.2)
    first = policy.propose(ctx)
    assert first.action["action"] == "observe"
    # The observation did not locate the tube either: the next way is asking for help.
    again = policy.propose(ctx)
    assert again.action["action"] == "request_assistance" and again.action["args"]["target"] == "station_acid"
    assert again.recovery == {"for": "phys.unlocated", "name": "ask_to_move_into_reach"}


def test_a_recorded_dirty_probe_rinses_before_the_measurement() -> None:
    record = _record("proc.probe_dirty", "measure", "rinse", way="rinse")
    policy = _policy()
    ctx = _context([record], holding="probe", reading=False)
    ctx.state.E["probe"].clean = False
    ctx.state.E["probe"].last_in = "another sample"
    act = {"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}
    if _verdict(act, ctx).allowed:
        pytest.skip("the gate does not block this state; nothing to pre-empt")
    policy.queue.append(("measure", act))
    first = policy.propose(ctx)
    assert first.action["action"] == "rinse" and first.recovery == {"for": "proc.probe_dirty", "name": "rinse"}


def test_inner_only_has_no_records_and_proposes_what_the_gate_then_blocks() -> None:
    policy = _policy("inner")
    ctx = _context([_record("phys.overflow", "pour", "smaller_dose")], beaker_g=88.0, capacity_ml=100.0)
    policy.propose(ctx)
    assert next(a for _, a in policy.queue if a["action"] == "pour")["args"]["mass_g"] > 2.0


def test_a_recorded_reach_block_is_checked_with_the_robots_limits() -> None:
    # The acid tube stands beyond the workspace; the camera located it, so only phys.reach knows.
    limits = ChemistryBench().robot_limits()
    ctx = _context([_record("phys.reach", "grasp", "replan", way="ask_to_move_into_reach")])
    ctx.limits = limits
    ctx.state.E["tube_acid"].pose = [0.6, 0.12, 0.09, 1.0, 0.0, 0.0, 0.0]
    grasp = {"action": "grasp", "args": {"object": "tube_acid", "at": [0.6, 0.12, 0.09]}}
    assert gate.check(grasp, gate.GateContext(ctx.state, ctx.inventory, limits)).code == "phys.reach"
    first = _policy().propose(ctx)
    assert first.action["action"] == "request_assistance" and first.action["args"] == {
        "request": "move_into_reach", "target": "station_acid", "reason": first.action["args"]["reason"]}
    assert "phys.reach" in first.action["args"]["reason"]


def _holding_source_beaker(ctx: OperatorContext, grams: float) -> None:
    """A source beaker of ``grams`` in the gripper (a beaker pours part of what it holds)."""
    ctx.inventory["source_beaker"] = {"id": "source_beaker", "kind": "beaker", "capacity_ml": 250.0, "radius_m": 0.0325, "height_m": 0.095, "location": "bench"}
    ctx.state.E["source_beaker"] = LabObject(id="source_beaker", kind="beaker", capacity_ml=250.0, location="gripper", liquid_mass_g=grams,
                                             pose=[0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0], confidence=0.9)
    ctx.state.A.holding = "source_beaker"


def test_a_pour_a_recorded_overflow_would_refuse_is_cut_to_what_fits() -> None:
    # 10 g in a 50 mL beaker: 90 % of its capacity leaves room for 35 g of the 45 g asked.
    policy = _policy()
    ctx = _context([_record("phys.overflow", "pour", "smaller_dose")], beaker_g=10.0, capacity_ml=50.0)
    _holding_source_beaker(ctx, 45.0)
    pour = {"action": "pour", "args": {"target": "beaker", "mass_g": 45.0, "kp": 2.0, "kd": 0.2, "pre_stop_g": 0.0}}
    assert _verdict(pour, ctx).code == "phys.overflow"
    policy.queue.append(("pour 45 g", pour))
    prop = policy.propose(ctx)
    assert prop.action["action"] == "pour" and 34.9 <= prop.action["args"]["mass_g"] <= 35.0
    assert _verdict(prop.action, ctx).allowed


def test_a_tube_pour_a_recorded_overflow_would_refuse_is_not_cut_a_tube_pours_whole() -> None:
    # The same cut from a tube would still deliver the whole tube (phys.tube_pours_whole): the
    # planner does not propose it.
    policy = _policy()
    ctx = _context([_record("phys.overflow", "pour", "smaller_dose")], beaker_g=10.0, capacity_ml=50.0, holding="tube_acid")
    ctx.state.E["tube_acid"].liquid_mass_g = 45.0
    pour = {"action": "pour", "args": {"target": "beaker", "mass_g": 45.0, "kp": 2.0, "kd": 0.2, "pre_stop_g": 0.0}}
    policy.queue.append(("pour 45 g", pour))
    prop = policy.propose(ctx)
    assert prop.action["action"] != "pour", prop.action
    assert _verdict(prop.action, ctx).allowed
