"""How the planner turns retrieved experience into its first dose and its next action."""

from __future__ import annotations

import pytest

from agents.goals import Goal
from agents.skills.labskill import ALL_SKILLS
from agents.methods import get_method
from agents.policies.operator import OperatorContext, RetrievedExperience
from agents.policies.planner import PlannerPolicy
from agents.policies.planner.experience import resolve_strength as _resolve_strength
from agents.state import LabObject, LabState, Reading
from sim.benches.chemistry import ChemistryBench


def _skill(i: str, k: float, score: float, rtol: float = 0.07, **extra) -> RetrievedExperience:
    # The retrieval score differs from the record's score: the planner weighs by the record's.
    return RetrievedExperience(id=i, kind="skill", text="", payload={"reagent": "HCl", "k": k, "_rtol": rtol, **extra},
                               condition={"task": "ph", "lab_id": "lab-1", "reagent": "HCl"}, retrieval_score=0.5, record_score=score)


def test_agreeing_strengths_give_their_score_weighted_mean() -> None:
    k, ids, _ = _resolve_strength([_skill("a", 0.90, 3.0), _skill("b", 0.93, 1.0)])
    assert k == pytest.approx((3 * 0.90 + 0.93) / 4)
    assert ids == ["a", "b"]


def test_fresh_strength_that_replaced_a_stale_one_wins_despite_a_lower_score() -> None:
    stale = _skill("stale", 0.90, 10.0)
    fresh = _skill("fresh", 1.12, 1.0, _replaces_k=0.90)
    k, ids, why = _resolve_strength([stale, fresh])
    assert k == pytest.approx(1.12)
    assert set(ids) == {"stale", "fresh"}  # both used: this trial's measurements judge both
    assert "superseded" in why


def test_disagreeing_strengths_without_provenance_take_the_best_supported() -> None:
    k, _, why = _resolve_strength([_skill("weak", 1.20, 1.0, rtol=0.2), _skill("strong", 0.90, 4.0, rtol=0.06)])
    assert k == pytest.approx(0.90)
    assert "disagreeing" in why


def _context(bench: ChemistryBench, experience: list[RetrievedExperience], tube_confidence: float) -> OperatorContext:
    inventory = {i["id"]: i for i in bench.inventory()}
    state = LabState()
    for item in inventory.values():
        state.E[item["id"]] = LabObject(id=item["id"], kind=item["kind"], reagent=item.get("reagent"), label_molar=item.get("label_molar"),
                                        capacity_ml=item.get("capacity_ml"), location=item.get("location"))
    for obj_id in ("tube_acid", "tube_base", "rod", "probe", "beaker"):
        state.E[obj_id].pose = [*bench._grasp_point(obj_id), 1.0, 0.0, 0.0, 0.0] if obj_id != "beaker" else [0.0, 0.0, 0.13, 1.0, 0.0, 0.0, 0.0]
        state.E[obj_id].confidence = 0.9
    state.E["tube_acid"].confidence = tube_confidence
    state.E["beaker"].liquid_mass_g = 50.0
    state.readings.append(Reading(target="beaker", ph=7.3, ec_us_cm=220.0, after_additions=0))
    return OperatorContext(goal=Goal(task="ph", target_ph=5.0), state=state, inventory=inventory, skills=list(ALL_SKILLS.values()),
                           experience=experience, step=9)


UNLOCATED_RULE = RetrievedExperience(id="exp-rule", kind="safety", text="Before grasp: check located",
                                     payload={"code": "phys.unlocated", "action": "grasp", "rule": {"before": "grasp", "check": "located", "remedy": "observe"}},
                                     condition={"task": "ph", "lab_id": "lab-1", "action": "grasp", "code": "phys.unlocated"}, retrieval_score=0.9, record_score=2.0)


def test_known_block_is_pre_empted_by_observing_before_the_grasp() -> None:
    bench = ChemistryBench()
    policy = PlannerPolicy()
    policy.reset(Goal(task="ph", target_ph=5.0), get_method("labevolver"))
    first = policy.propose(_context(bench, [UNLOCATED_RULE, _skill("exp-k", 0.95, 2.0)], tube_confidence=0.3))
    assert first.action["action"] == "observe"
    assert "exp-rule" in first.used_experience and "exp-k" in first.used_experience


def test_without_the_rule_the_planner_walks_into_the_block() -> None:
    policy = PlannerPolicy()
    policy.reset(Goal(task="ph", target_ph=5.0), get_method("labevolver"))
    first = policy.propose(_context(ChemistryBench(), [_skill("exp-k", 0.95, 2.0)], tube_confidence=0.3))
    assert first.action == {"action": "grasp", "args": {"object": "tube_acid", "at": pytest.approx(list(ChemistryBench()._grasp_point("tube_acid")), abs=1e-3)}}


def test_remembered_strength_sets_the_first_dose_unhedged() -> None:
    goal = Goal(task="ph", target_ph=5.0)
    doses = {}
    for name, experience in (("none", []), ("k", [_skill("exp-k", 0.80, 2.0)])):
        policy = PlannerPolicy()
        policy.reset(goal, get_method("labevolver"))
        ctx = _context(ChemistryBench(), experience, tube_confidence=0.9)
        policy.propose(ctx)  # grasp the tube
        doses[name] = next(act for _, act in policy.queue if act["action"] == "dispense")["args"]["mass_g"]
    # k = 0.8 means a weaker bottle: more grams; and no 0.85 hedge.
    assert doses["k"] == pytest.approx(doses["none"] / 0.85 / 0.80, rel=0.03)


def test_records_that_each_claim_to_replace_the_other_settle_nothing() -> None:
    a = _skill("a", 1.00, 2.0, _replaces_k=0.90)
    b = _skill("b", 0.90, 3.0, _replaces_k=1.00)
    k, ids, why = _resolve_strength([a, b])
    assert k == pytest.approx(0.90) and set(ids) == {"a", "b"}
    assert "superseded" not in why


def test_when_a_bottle_returns_to_an_old_strength_the_later_claim_holds() -> None:
    # b replaced a's strength first (new bottle); then a bottle like a's came back and a trial
    # that trusted b missed, confirmed a again and noted that it replaces b.
    a = _skill("a", 0.90, 2.0, _replaces_k=1.00, _noted_at=2000.0)
    b = _skill("b", 1.00, 30.0, _replaces_k=0.90, _noted_at=1000.0)
    k, ids, why = _resolve_strength([a, b])
    assert k == pytest.approx(0.90) and "superseded" in why


def _kcl(i: str, k: float) -> RetrievedExperience:
    return RetrievedExperience(id=i, kind="skill", text="", payload={"reagent": "KCl", "k": k, "_rtol": 0.1},
                               condition={"task": "phec", "lab_id": "lab-1", "reagent": "KCl"}, retrieval_score=0.5, record_score=2.0)


def _phec_plan(experience: list[RetrievedExperience]) -> list[dict]:
    goal = Goal(task="phec", target_ph=6.0, target_ec_us_cm=300.0)
    policy = PlannerPolicy()
    policy.reset(goal, get_method("labevolver"))
    ctx = _context(ChemistryBench(), experience, tube_confidence=0.9)
    ctx.goal = goal
    first = policy.propose(ctx)
    return [first.action, *(a for _, a in policy.queue)]


def test_phec_with_both_strengths_remembered_adds_acid_and_salt_then_measures_once() -> None:
    plan = _phec_plan([_skill("exp-k", 0.95, 2.0), _kcl("exp-kcl", 1.05)])
    names = [a["action"] for a in plan]
    dispensed = [a["args"]["reagent"] for a in plan if a["action"] == "dispense"]
    assert dispensed == ["HCl", "KCl"]
    assert names.count("measure") == 1 and names.index("measure") > max(i for i, n in enumerate(names) if n == "pour")
    assert all(a["args"]["mass_g"] >= 0.1 for a in plan if a["action"] in ("dispense", "pour"))


def test_phec_without_the_salts_strength_doses_the_ph_first_and_measures_between() -> None:
    plan = _phec_plan([_skill("exp-k", 0.95, 2.0)])
    assert [a["args"]["reagent"] for a in plan if a["action"] == "dispense"] == ["HCl"]
    assert [a["action"] for a in plan].count("measure") == 1
