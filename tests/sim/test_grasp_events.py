"""A slip and a drop in a real trial: the lab refuses the action, the stream carries a ``grasp``
event right after the dispatch that reported it, and the Operator recovers from it."""

from __future__ import annotations

import pytest

from agents.goals import Goal
from labconsole.session import RunSpec, Session, run_trial
from sim import FaultConfig, Lab, LabCfg

POUR = Goal(task="pour", liquid="water", target_mass_g=20.0)


def _trial(cfg: LabCfg) -> tuple[object, list[dict]]:
    events: list[dict] = []
    session = Session(Lab(cfg))
    try:
        result = run_trial(session, RunSpec(goal=POUR, method="inner", seed=1, camera_events=False, max_steps=40), subscribers=[events.append])
    finally:
        session.close()
    return result, events


def _grasp_events(events: list[dict]) -> list[tuple[dict, dict]]:
    """Each grasp event with the event before it (the dispatch that reported it)."""
    return [(events[i - 1], e) for i, e in enumerate(events) if e["type"] == "grasp"]


@pytest.fixture(scope="module")
def dropped():
    # The gripper opens on the first carry (the injected fault): the source falls for real.
    return _trial(LabCfg(faults=FaultConfig(triggers={"dropped_object": (1,)})))


def test_a_drop_is_a_grasp_event_right_after_its_dispatch(dropped):
    _, events = dropped
    (dispatch, grasp), *_ = _grasp_events(events)
    assert dispatch["type"] == "dispatch" and dispatch["data"]["fault"] == "object.dropped"
    data = grasp["data"]
    assert (data["outcome"], data["object"], data["holding"]) == ("dropped", "source_beaker", None)
    assert data["opening_m"] is not None and data["force_n"] is not None


def test_after_a_drop_the_operator_looks_before_it_grasps_again(dropped):
    _, events = dropped
    acts = [e["data"]["action"]["action"] for e in events if e["type"] == "dispatch"]
    first = next(i for i, e in enumerate(e for e in events if e["type"] == "dispatch") if e["data"].get("fault") == "object.dropped")
    assert "observe" in acts[first + 1:first + 3]


def test_a_grip_planned_from_a_wrong_belief_fails_in_the_pour_and_the_stream_says_so():
    # The sheet says the source beaker weighs 2 g and holds 25 g: the planner closes with its
    # least force, and the 180 g beaker turns out of the pads in the pour's tilt. (At the bench's
    # 4 ms step; stepped at 1 ms the same 5 N grip holds it, docs/simulator.md "Held loads at the
    # 4 ms step": what fails here is the step's creep as much as the force.)
    _, events = _trial(LabCfg(sheet_notes={"source_beaker": {"mass_g": 2.0, "liquid_g": 25.0}}))
    grasps = [e["data"]["action"]["args"] for e in events if e["type"] == "dispatch" and e["data"]["action"]["action"] == "grasp"]
    assert grasps[0]["force_n"] == 5.0  # the planner's force for what it believed, not for the truth
    failed = [(d, g) for d, g in _grasp_events(events) if g["data"]["outcome"] in ("slipped", "dropped")]
    assert failed, "the light grip held"
    dispatch, grasp = failed[0]
    assert dispatch["data"]["action"]["action"] == "pour" and dispatch["data"]["fault"] == grasp["data"]["fault"]
    assert grasp["data"]["object"] == "source_beaker" and grasp["data"]["during"] == "pour" and grasp["data"]["force_n"] == 5.0


def test_after_a_slip_or_a_drop_the_planner_grasps_that_object_harder():
    from agents.methods import METHODS
    from agents.policies.operator import OperatorContext
    from agents.policies.planner import PlannerPolicy
    from agents.state import LabObject, LabState

    policy = PlannerPolicy()
    policy.reset(POUR, METHODS["inner"])
    state = LabState()
    state.E["source_beaker"] = LabObject(id="source_beaker", kind="beaker", capacity_ml=250.0, liquid_mass_g=120.0, pose=[-0.17, -0.06, 0.085, 1, 0, 0, 0], confidence=1.0)
    inventory = {"source_beaker": {"id": "source_beaker", "kind": "beaker", "capacity_ml": 250.0, "height_m": 0.095, "mass_g": 62.0}}
    limits = {"gripper": Lab(LabCfg(camera=False)).robot_limits()["gripper"]}
    ctx = OperatorContext(goal=POUR, state=state, inventory=inventory, skills=[], limits=limits)
    grasp = {"action": "grasp", "args": {"object": "source_beaker"}}
    first = policy._ground(grasp, ctx)["args"]["force_n"]
    ctx.history = [{"action": {"action": "pour", "args": {}}, "ok": False, "feedback": {"dropped": "source_beaker"}}]
    policy._on_exception({"source": "dispatch", "code": "object.dropped"}, ctx)
    assert policy._ground(grasp, ctx)["args"]["force_n"] == pytest.approx(1.5 * first, abs=0.1)
