"""The state fingerprint: stable for one state, and it separates states the gate tells apart.

The loop gates an approved action again when the state's fingerprint moved while a person
decided; a fingerprint that merges two states with different verdicts lets an action through
on a state it was never checked against (issue 14, item 7).
"""

from __future__ import annotations

import json

from hypothesis import given, settings
from hypothesis import strategies as st

from agents.safety import gate
from agents.state import Addition, LabObject, LabState, Reading, state_fingerprint
from tests.agents.conftest import INVENTORY, LIMITS

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
unit = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)
maybe = lambda s: st.none() | s  # noqa: E731


@st.composite
def lab_states(draw) -> LabState:
    s = LabState()
    for item in INVENTORY:
        pose = draw(maybe(st.lists(finite, min_size=7, max_size=7)))
        s.E[item["id"]] = LabObject(id=item["id"], kind=item["kind"], pose=pose, confidence=draw(unit), capacity_ml=item.get("capacity_ml"),
                                    reagent=item.get("reagent"), label_molar=item.get("label_molar"), liquid_mass_g=draw(maybe(finite)),
                                    stirred_since_addition=draw(st.booleans()), clean=draw(st.booleans()), location=item.get("location"))
    s.A.holding = draw(st.sampled_from([None, "tube_acid", "probe", "rod"]))
    s.A.gripper = "closed" if s.A.holding else "open"
    s.O.balance_g = draw(maybe(finite))
    s.additions = draw(st.lists(st.builds(Addition, st.sampled_from(["HCl", "NaOH", "KCl"]), finite, maybe(finite), finite), max_size=4))
    s.readings = draw(st.lists(st.builds(Reading, maybe(finite), maybe(finite), st.integers(0, 4)), max_size=4))
    s.dispensed_g = draw(st.dictionaries(st.sampled_from(["HCl", "NaOH"]), finite, max_size=2))
    return s


@settings(max_examples=60, deadline=None)
@given(lab_states())
def test_the_same_state_has_the_same_fingerprint(state: LabState) -> None:
    assert state_fingerprint(state) == state_fingerprint(state)
    assert state_fingerprint(state.copy()) == state_fingerprint(state)


@settings(max_examples=60, deadline=None)
@given(lab_states())
def test_a_state_survives_its_json_round_trip_with_its_fingerprint(state: LabState) -> None:
    back = LabState.from_dict(json.loads(json.dumps(state.to_dict())))
    assert back.to_dict() == state.to_dict()
    assert state_fingerprint(back) == state_fingerprint(state)


@settings(max_examples=60, deadline=None)
@given(lab_states(), st.sampled_from([o["id"] for o in INVENTORY]), unit)
def test_states_with_different_confidence_have_different_fingerprints(state: LabState, obj: str, confidence: float) -> None:
    other = state.copy()
    other.E[obj].confidence = confidence
    assert (state_fingerprint(other) == state_fingerprint(state)) == (confidence == state.E[obj].confidence)


def test_confidence_either_side_of_the_gate_threshold_is_told_apart(state, inventory) -> None:
    grasp = {"action": "grasp", "args": {"object": "tube_acid"}}
    located, lost = state.copy(), state.copy()
    located.E["tube_acid"].confidence, lost.E["tube_acid"].confidence = 0.504, 0.496
    verdicts = [gate.check(grasp, gate.GateContext(s, inventory, LIMITS)).allowed for s in (located, lost)]
    assert verdicts == [True, False], "the gate treats them differently"
    assert state_fingerprint(located) != state_fingerprint(lost)
