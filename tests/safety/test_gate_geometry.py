"""Issue 14, findings 4 and 7 (semantic skills): the gate reasons about where the gripper goes,
on the real bench's limits and the agent's own s_0 of it. Each block has its allowed near case."""

from __future__ import annotations

import numpy as np
import pytest

from agents.perception.observer import Observer
from agents.safety.dryrun import DryRun
from agents.safety.gate import GateContext, check


def _gate(act, bench, state=None):
    _, inventory, limits, s0 = bench
    return check(act, GateContext(state or s0, inventory, limits))


def _holding(bench, obj: str):
    state = bench[3].copy()
    state.A.holding, state.A.gripper = obj, "closed"
    state.E[obj].location = "gripper"
    state.E[obj].pose = [*state.A.tool_pose[:3], 1.0, 0.0, 0.0, 0.0]
    return state


def test_a_grasp_far_from_the_object_is_blocked_and_one_at_its_pose_is_allowed(bench) -> None:
    s0 = bench[3]
    v = _gate({"action": "grasp", "args": {"object": "rod", "at": [0, 0, 0]}}, bench)
    assert (v.allowed, v.code, v.field) == (False, "phys.grasp_pose", "args.at"), v
    at = [round(x, 4) for x in s0.E["rod"].pose[:3]]
    assert _gate({"action": "grasp", "args": {"object": "rod", "at": at}}, bench).allowed
    near = [at[0], at[1] + 0.006, at[2]]
    assert _gate({"action": "grasp", "args": {"object": "rod", "at": near}}, bench).allowed
    far = [at[0], at[1] + 0.012, at[2]]
    assert _gate({"action": "grasp", "args": {"object": "rod", "at": far}}, bench).code == "phys.grasp_pose"


@pytest.mark.parametrize("obj", ["station_acid", "rinse_cup", "station_water"])
def test_stations_and_the_rinse_cup_are_not_graspable(bench, obj: str) -> None:
    v = _gate({"action": "grasp", "args": {"object": obj}}, bench)
    assert (v.allowed, v.code) == (False, "phys.not_graspable"), v
    assert _gate({"action": "grasp", "args": {"object": "tube_acid"}}, bench).allowed


def test_a_tube_placed_inside_the_sample_beaker_is_blocked(bench) -> None:
    state = _holding(bench, "tube_acid")
    beaker = state.E["beaker"].pose
    v = _gate({"action": "place", "args": {"location": "beaker", "at": [beaker[0], beaker[1], 0.1]}}, bench, state)
    assert (v.allowed, v.code) == (False, "phys.place_location"), v  # a beaker is not a place
    v = _gate({"action": "place", "args": {"location": "balance", "at": [beaker[0], beaker[1], 0.1]}}, bench, state)
    assert (v.allowed, v.code) == (False, "phys.place_spot"), v  # a tube does not stand on its own
    assert _gate({"action": "place", "args": {"location": "home"}}, bench, state).allowed


def test_the_probe_placed_on_the_bench_top_is_blocked(bench) -> None:
    state = _holding(bench, "probe")
    v = _gate({"action": "place", "args": {"location": "bench", "at": [-0.15, -0.05, 0.08]}}, bench, state)
    assert (v.allowed, v.code, v.field) == (False, "phys.place_spot", "args.location"), v
    assert _gate({"action": "place", "args": {"location": "home"}}, bench, state).allowed


def test_a_beaker_goes_on_a_free_level_spot_of_the_bench_only(bench) -> None:
    state = _holding(bench, "beaker")
    h = bench[1]["beaker"]["height_m"]
    ok = {"action": "place", "args": {"location": "bench", "at": [-0.15, -0.05, h / 2]}}
    assert _gate(ok, bench, state).allowed, _gate(ok, bench, state)
    for at, why in (
        ([-0.15, -0.05, h / 2 + 0.05], "in the air"),
        ([-0.15, -0.05, h / 2 - 0.03], "into the bench"),
        ([-0.2, 0.12, h / 2], "on the tube rack"),
        ([-0.2, 0.222, h / 2], "into the acid station"),
        ([0.0, -0.05, h / 2], "on the balance housing"),
        ([0.8, 0.0, h / 2], "off the bench"),
    ):
        v = _gate({"action": "place", "args": {"location": "bench", "at": at}}, bench, state)
        assert not v.allowed and v.code in ("phys.place_spot", "phys.place_occupied", "phys.reach"), (why, v)
    no_at = _gate({"action": "place", "args": {"location": "bench"}}, bench, state)
    assert (no_at.code, no_at.field) == ("phys.place_spot", "args.at")


def test_reach_is_the_arms_envelope_not_the_box(bench) -> None:
    # Inside the datasheet box, outside the arm's reach: the simulator faults motion.unreachable.
    lab = bench[0]
    assert not lab.reachable([0.46, -0.16, 0.0])
    v = _gate({"action": "move_to", "args": {"target": "beaker", "at": [0.46, -0.16, 0.0]}}, bench)
    assert (v.allowed, v.code, v.field) == (False, "phys.reach", "args.at"), v
    assert _gate({"action": "move_to", "args": {"target": "beaker", "at": [0.1, 0.0, 0.3]}}, bench).allowed


def test_the_envelope_never_calls_an_unreachable_point_reachable(bench) -> None:
    lab, _, limits, _ = bench
    rng = np.random.default_rng(14)
    lo, hi = np.array(limits["reach_min"]), np.array(limits["reach_max"])
    wrong = []
    for p in lo + (hi - lo) * rng.random((400, 3)):
        act = {"action": "move_to", "args": {"target": "beaker", "at": p.round(4).tolist()}}
        if _gate(act, bench).allowed and not lab.reachable(p.round(4)):
            wrong.append(p.tolist())
    assert not wrong


def test_an_amount_below_a_real_minimum_is_refused(bench) -> None:
    state = _holding(bench, "tube_acid")
    v = _gate({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 5e-324}}, bench, state)
    assert (v.allowed, v.code) == (False, "phys.min_amount"), v
    assert _gate({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 0.005}}, bench, state).allowed


def test_the_trial_gate_blocks_a_semantic_skill_with_the_verdict_validate_gives(bench) -> None:
    lab, inventory, limits, s0 = bench
    bad = {"action": "add_reagent", "args": {"reagent": "HCl", "mass_g": 14.0, "target": "beaker"}}
    dry = DryRun(Observer(list(inventory.values())), s0, inventory, limits).step(bad)
    trial = _gate(bad, bench)
    assert not dry.allowed and not trial.allowed
    assert (trial.code, trial.layer) == (dry.code, dry.layer) == ("phys.overflow", "physical")
    good = {"action": "add_reagent", "args": {"reagent": "HCl", "mass_g": 1.0, "target": "beaker"}}
    assert DryRun(Observer(list(inventory.values())), s0, inventory, limits).step(good).allowed
    v = _gate(good, bench)  # validate expands it; the trial loop dispatches atomic steps only
    assert (v.allowed, v.code) == (False, "proc.not_atomic") and "grasp" in v.remedy


def test_validate_in_a_fresh_process_runs_every_rule() -> None:
    # The dry run registers the layers' rules itself: a process that imports only the dry run
    # (as `labconsole validate` does) must not gate with an empty rule list.
    import subprocess
    import sys

    code = "import agents.safety.dryrun; from agents.safety.rules import RULES; print(len(RULES) > 20)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"
