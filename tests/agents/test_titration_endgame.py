"""The titration's last step: a dose smaller than a tube pours is worth pouring only if the
smallest pour lands nearer the target than the reading already is."""

from __future__ import annotations

import pytest

from agents.goals import Goal
from agents.methods import get_method
from agents.policies.operator import OperatorContext, Proposal
from agents.policies.planner import PlannerPolicy
from agents.skills.labskill import ALL_SKILLS
from agents.state import Addition, LabObject, LabState, Reading
from sim.benches.chemistry import ChemistryBench


RECORD = [(None, 7.31, 227.0), (("HCl", 3.65, 3.733), 6.26, 216.0), (("HCl", 0.89, 0.889), None, 217.0)]


def _context(upto: int, last_ph: float) -> OperatorContext:
    """A pH 5 trial's record up to its ``upto``-th reading (seed 1001's with friction grasps:
    7.31, 3.65 g HCl, 6.26, 0.89 g HCl, then ``last_ph``)."""
    bench = ChemistryBench()
    inventory = {i["id"]: i for i in bench.inventory()}
    state = LabState()
    for item in inventory.values():
        state.E[item["id"]] = LabObject(id=item["id"], kind=item["kind"], reagent=item.get("reagent"), label_molar=item.get("label_molar"),
                                        capacity_ml=item.get("capacity_ml"), location=item.get("location"))
    state.E["beaker"].liquid_mass_g = 50.0
    for added, ph, ec in RECORD[: upto + 1]:
        if added is not None:
            state.additions.append(Addition(*added))
            state.E["beaker"].liquid_mass_g += added[1]
        state.readings.append(Reading(target="beaker", ph=last_ph if ph is None else ph, ec_us_cm=ec, after_additions=len(state.additions)))
    return OperatorContext(goal=Goal(task="ph", target_ph=5.0), state=state, inventory=inventory, skills=list(ALL_SKILLS.values()),
                           experience=[], step=10 * upto)


def _after_the_record(method: str, last_ph: float) -> Proposal:
    """The planner's proposal at the record's last reading, having seen each reading in turn
    (it refits its sample model to each)."""
    policy = PlannerPolicy()
    policy.reset(Goal(task="ph", target_ph=5.0), get_method(method))
    for upto in range(len(RECORD)):
        policy.queue.clear()  # what it planned after a reading: the record says what was done
        proposal = policy.propose(_context(upto, last_ph))
    return proposal


@pytest.mark.parametrize("method", ["inner", "labevolver"])
def test_inside_the_tolerance_it_stops_when_the_smallest_pour_would_land_farther_out(method: str) -> None:
    # At 5.16 the model wants 0.046 g; the 0.1 g a tube pours lands at ~4.82 (the lab's own
    # reading after it was 4.80): inside the tolerance but farther from 5.0 than 5.16 is.
    p = _after_the_record(method, 5.16)
    assert p.action["action"] == "finish"
    assert "below what a tube pours" in p.action["args"]["report"]


def test_inside_the_tolerance_it_pours_the_minimum_when_that_lands_nearer() -> None:
    # At 5.19 the same 0.1 g lands nearer 5.0 than the reading: the dose is worth its pour.
    p = _after_the_record("inner", 5.19)
    assert p.intent.startswith("add 0.100 g HCl")


def test_outside_the_tolerance_it_doses_even_when_the_minimum_overshoots() -> None:
    p = _after_the_record("inner", 5.24)
    assert p.intent.startswith("add ") and "HCl" in p.intent
