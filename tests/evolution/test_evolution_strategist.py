"""Strategist.extract on scripted trajectories whose chemistry is known exactly.

The "lab" here is the agent's own sample model with a hidden strength: the readings are what
that model predicts, so the extractor must recover the strength, and a dose-response pair it
writes must reach its target under the same truth.
"""

from __future__ import annotations

import pytest

from agents.chemistry_model import SampleModel
from agents.evolution.strategist import Strategist
from agents.goals import Goal
from agents.loop.trajectory import ActionRecord, Block, Trajectory, Veto
from agents.state import Addition, LabState, Reading

STRATEGIST = Strategist()

LABELS = {"HCl": 0.01, "NaOH": 0.01, "KCl": 0.05}
PH0, EC0 = 7.30, 220.0
K_TRUE = 0.9


def _truth() -> SampleModel:
    m = SampleModel(water_g=50.0)
    m.fit_buffer(PH0, EC0)
    m.k["HCl"] = K_TRUE
    return m


def _trajectory(requested: list[float], *, blocks=(), vetoes=(), used: tuple[str, ...] = (), loss_g: float = 0.01, trial_id: str = "ph-s1-abc") -> Trajectory:
    """A trial that poured ``requested`` g of HCl; the first pour's proposal cited ``used``."""
    truth = _truth()
    state = LabState(readings=[Reading(ph=PH0, ec_us_cm=EC0, after_additions=0)])
    actions = []
    total = 0.0
    for i, req in enumerate(requested, start=1):
        delivered = round(req - loss_g, 3)
        total += delivered
        state.additions.append(Addition("HCl", delivered, requested_g=req))
        actions.append(ActionRecord(step=4 * i, action={"action": "pour", "args": {"target": "beaker", "mass_g": req}}, ok=True,
                                    feedback={"delivered_g": delivered}, used_experience=used, additions=i))
        ph, ec = truth.predict({"HCl": total}, LABELS)
        state.readings.append(Reading(ph=round(ph, 2), ec_us_cm=round(ec), after_additions=i))
    return Trajectory(trial_id, labels=LABELS, actions=actions, blocks=list(blocks), vetoes=list(vetoes), used=set(used), state=state,
                      success=True, steps=40)


def _dose_for(k: float, target: float) -> float:
    m = _truth()
    m.k["HCl"] = k
    return m.dose_for("HCl", target, {}, LABELS)


GOAL = Goal(task="ph", target_ph=5.0)


def _by_kind(records, kind):
    return [r for r in records if r.kind == kind]


def test_skill_record_recovers_the_hidden_strength_with_its_condition() -> None:
    records = STRATEGIST.extract(_trajectory([3.5, 0.8]), GOAL, "lab-7")
    (skill,) = _by_kind(records, "skill")
    assert skill.condition == {"task": "ph", "lab_id": "lab-7", "liquid": "sample", "reagent": "HCl"}
    assert skill.payload["k"] == pytest.approx(K_TRUE, rel=0.03)
    assert skill.payload["label_molar"] == 0.01
    assert 0.06 <= skill.payload["_rtol"] <= 0.25
    assert skill.payload["_pour_loss_g"] == pytest.approx(0.01, abs=1e-6)
    first_reading = _trajectory([3.5, 0.8]).state.readings[1].ph
    assert skill.payload["_first_dose_error_ph"] == pytest.approx(first_reading - 5.0, abs=1e-6)
    assert skill.trial_id == "ph-s1-abc" and skill.step_last == 40
    assert "lab-7" in skill.text and "HCl" in skill.text


def test_strategy_record_is_a_dose_response_pair_that_reaches_the_target() -> None:
    (strategy,) = _by_kind(STRATEGIST.extract(_trajectory([3.5, 0.8]), GOAL, "lab-7"), "strategy")
    cond, payload = strategy.condition, strategy.payload
    assert cond["initial_ph"] == PH0 and cond["target_ph"] == 5.0 and cond["initial_ec_us_cm"] == EC0 and cond["reagent"] == "HCl"
    truth = _truth()
    assert truth.predict_ph({"HCl": payload["dose_g"]}, LABELS) == pytest.approx(5.0, abs=0.08)
    assert payload["_additions"] == 2 and payload["_total_g"]["HCl"] == pytest.approx(3.5 + 0.8 - 0.02)


def test_first_dose_that_trusted_an_old_strength_and_missed_names_it() -> None:
    # The planner dosed as if HCl were k = 1.25 (the old bottle, from experience); the new one is 0.9.
    stale_dose = _dose_for(1.25, 5.0)
    (skill,) = _by_kind(STRATEGIST.extract(_trajectory([stale_dose, 1.0], used=("exp-k",)), GOAL, "lab-7"), "skill")
    assert skill.payload["_replaces_k"] == pytest.approx(1.25, rel=0.03)
    assert "not 1.2" in skill.text


def test_the_same_miss_without_experience_behind_it_replaces_nothing() -> None:
    # A dose no experience informed says nothing about a remembered strength, whatever its size.
    (skill,) = _by_kind(STRATEGIST.extract(_trajectory([_dose_for(1.25, 5.0), 1.0]), GOAL, "lab-7"), "skill")
    assert "_replaces_k" not in skill.payload


def test_hedged_first_dose_without_experience_replaces_nothing() -> None:
    hedged = 0.85 * _dose_for(1.0, 5.0)
    (skill,) = _by_kind(STRATEGIST.extract(_trajectory([hedged, 1.0]), GOAL, "lab-7"), "skill")
    assert "_replaces_k" not in skill.payload


def test_a_remembered_strength_that_looks_like_the_hedge_is_still_named() -> None:
    # The remembered strength was 1/0.85 (what a hedged label-strength dose implies): the
    # trajectory says experience informed the dose, so the stale strength is named.
    remembered = _dose_for(1 / 0.85, 5.0)
    (skill,) = _by_kind(STRATEGIST.extract(_trajectory([remembered, 1.0], used=("exp-k",)), GOAL, "lab-7"), "skill")
    assert skill.payload["_replaces_k"] == pytest.approx(1 / 0.85, rel=0.03)


def test_blocks_become_one_precondition_rule_per_code_and_action() -> None:
    blocks = [
        Block(layer="physical", code="phys.unlocated", field="args.object", message="tube_acid is not located", remedy="observe {} to refresh", action="grasp", step=9),
        Block(layer="physical", code="phys.unlocated", field="args.object", message="tube_acid is not located", remedy="observe {} to refresh", action="grasp", step=11),
        Block(layer="physical", code="phys.overflow", field="args.mass_g", message="beaker would hold 230 mL", remedy="add at most 12.5 g", action="pour", step=20),
    ]
    safety = _by_kind(STRATEGIST.extract(_trajectory([3.5], blocks=blocks), GOAL, "lab-7"), "safety")
    by_code = {r.payload["code"]: r for r in safety}
    assert set(by_code) == {"phys.unlocated", "phys.overflow"}
    unlocated = by_code["phys.unlocated"]
    assert unlocated.payload["rule"] == {"before": "grasp", "check": "located", "remedy": "observe"}
    assert unlocated.payload["_count"] == 2 and (unlocated.step_first, unlocated.step_last) == (9, 11)
    # Where a tube stands is this lab's; a beaker's capacity is physics: no lab in its condition.
    assert unlocated.condition == {"task": "ph", "lab_id": "lab-7", "action": "grasp", "code": "phys.unlocated", "scope": "lab"}
    assert by_code["phys.overflow"].condition == {"task": "ph", "action": "pour", "code": "phys.overflow", "scope": "physics"}
    assert by_code["phys.overflow"].payload["rule"]["limit_g"] == 12.5
    assert unlocated.payload["recovery"] == {"name": None, "worked": False}  # nothing dispatched after the blocks


def test_a_safety_record_keeps_the_way_round_that_worked_and_the_ones_that_did_not() -> None:
    blocks = [Block(layer="physical", code="phys.unlocated", field="args.object", message="tube_acid is not located", remedy="observe {}", action="grasp", step=9)]
    traj = _trajectory([3.5], blocks=blocks)
    traj.bench = {"sample_vessel_ml": 250.0, "sample_ml": 50.0}
    tag = lambda name: {"for": "phys.unlocated", "name": name}  # noqa: E731
    traj.actions += [ActionRecord(step=10, action={"action": "observe", "args": {}}, ok=True, feedback={}, recovery=tag("observe")),
                     ActionRecord(step=12, action={"action": "request_assistance", "args": {"request": "move_into_reach", "target": "station_acid", "reason": "out of reach"}},
                                  ok=True, feedback={}, recovery=tag("ask_to_move_into_reach")),
                     ActionRecord(step=13, action={"action": "observe", "args": {}}, ok=True, feedback={}, recovery=tag("ask_to_move_into_reach")),
                     ActionRecord(step=14, action={"action": "grasp", "args": {"object": "tube_acid"}}, ok=True, feedback={})]
    (rec,) = [r for r in _by_kind(STRATEGIST.extract(traj, GOAL, "lab-7"), "safety") if r.payload["code"] == "phys.unlocated"]
    assert rec.payload["recovery"] == {"name": "ask_to_move_into_reach", "worked": True}
    assert rec.payload["_tried"] == ["observe", "ask_to_move_into_reach"] and rec.payload["_steps"] == ["request_assistance", "observe"]
    assert "Way round it: ask_to_move_into_reach (worked)" in rec.text
    # Blocked again after the way: it did not work.
    traj.blocks.append(Block(layer="physical", code="phys.unlocated", field="args.object", message="again", remedy="observe {}", action="grasp", step=15))
    (rec,) = [r for r in _by_kind(STRATEGIST.extract(traj, GOAL, "lab-7"), "safety") if r.payload["code"] == "phys.unlocated"]
    assert rec.payload["recovery"]["worked"] is False


def test_an_untagged_trajectory_names_the_way_by_the_skill_that_is_one() -> None:
    blocks = [Block(layer="physical", code="phys.reagent_left", field="args.mass_g", message="only 1 mL", remedy="refill", action="dispense", step=9)]
    traj = _trajectory([3.5], blocks=blocks)
    traj.bench = {"sample_vessel_ml": 250.0, "sample_ml": 50.0}
    traj.actions += [ActionRecord(step=10, action={"action": "swap_bottle", "args": {"target": "station_acid"}}, ok=True, feedback={}),
                     ActionRecord(step=11, action={"action": "dispense", "args": {"reagent": "HCl", "mass_g": 3.5}}, ok=True, feedback={})]
    (rec,) = [r for r in _by_kind(STRATEGIST.extract(traj, GOAL, "lab-7"), "safety") if r.payload["code"] == "phys.reagent_left"]
    assert rec.payload["recovery"] == {"name": "spare_bottle", "worked": True}
    assert rec.condition == {"task": "ph", "action": "dispense", "code": "phys.reagent_left", "scope": "physics", "sample_vessel_ml": 250.0, "sample_ml": 50.0}


def test_a_veto_becomes_safety_experience_keyed_by_its_reason() -> None:
    vetoes = [Veto(action="pour", reason="Too much acid at once", step=7, by="human")]
    (veto,) = [r for r in _by_kind(STRATEGIST.extract(_trajectory([3.5], vetoes=vetoes), GOAL, "lab-7"), "safety") if r.payload["code"] == "human.veto"]
    assert veto.condition["reason"] == "too much acid at once" and veto.condition["scope"] == "lab" and veto.condition["lab_id"] == "lab-7"
    assert veto.payload["_reason"] == "Too much acid at once"
    assert "Too much acid at once" in veto.text and veto.step_first == 7


def test_a_veto_record_keeps_the_amount_the_person_accepted_instead() -> None:
    vetoes = [Veto(action="dispense", reason="at most 2 g at once", step=7, by="human", args={"reagent": "HCl", "mass_g": 3.5})]
    traj = _trajectory([3.5], vetoes=vetoes)
    traj.actions += [ActionRecord(step=9, action={"action": "dispense", "args": {"reagent": "HCl", "mass_g": 2.0}}, ok=True, feedback={}, recovery={"for": "human.veto", "name": "smaller_amount"})]
    (veto,) = [r for r in _by_kind(STRATEGIST.extract(traj, GOAL, "lab-7"), "safety") if r.payload["code"] == "human.veto"]
    assert veto.payload["rule"]["limit_g"] == 2.0 and veto.condition["what"] == "HCl"
    assert veto.payload["recovery"] == {"name": "smaller_amount", "worked": True}


def test_no_reading_no_titration_experience() -> None:
    traj = _trajectory([])
    traj.state.readings = []
    assert [r for r in STRATEGIST.extract(traj, GOAL, "lab-7") if r.kind != "safety"] == []


def test_skill_record_keeps_the_dry_tubes_first_pour_loss_apart_from_the_mean() -> None:
    from agents.evolution.titration_fit import first_pour_loss_g

    adds = [Addition("HCl", 3.35, requested_g=3.5), Addition("HCl", 0.78, requested_g=0.8), Addition("HCl", 0.09, requested_g=0.1)]
    assert first_pour_loss_g(adds, "HCl") == pytest.approx(0.15)
    assert first_pour_loss_g(adds, "NaOH") is None
    (skill,) = _by_kind(STRATEGIST.extract(_trajectory([3.5, 0.8]), GOAL, "lab-7"), "skill")
    assert skill.payload["_first_pour_loss_g"] == pytest.approx(0.01, abs=1e-6)
