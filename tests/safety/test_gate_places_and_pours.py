"""Issue 25, the gate's geometry: surfaces and footprints, the place's location, occupancy through
a dry run, a pour's target on the balance, a partial pour from a tube. On the real bench's limits
and the agent's own s_0 of it; each block has its allowed near case."""

from __future__ import annotations

import copy

import pytest

from agents.safety.dryrun import DryRun
from agents.safety.gate import GateContext, check

PAN_Z = 0.045  # the balance pan's top, m (robot_limits()["surfaces"])


def _gate(act, bench, state, limits=None):
    _, inventory, bench_limits, _ = bench
    return check(act, GateContext(state, inventory, limits or bench_limits))


def _holding(bench, obj: str):
    state = bench[3].copy()
    state.A.holding, state.A.gripper = obj, "closed"
    state.E[obj].location = "gripper"
    state.E[obj].pose = [*state.A.tool_pose[:3], 1.0, 0.0, 0.0, 0.0]
    return state


def _place(location: str, at: list[float]) -> dict:
    return {"action": "place", "args": {"location": location, "at": [round(v, 4) for v in at]}}


def _grasp(obj: str):
    """A grasp at the object's pose as the dry run believes it when the step comes."""
    return lambda dry: {"action": "grasp", "args": {"object": obj, "at": [round(v, 4) for v in dry.state.E[obj].pose[:3]]}}


@pytest.fixture(scope="module")
def pour_bench():
    """The pour scenario's dry run: an empty 100 mL beaker on the pan, a 250 mL source beaker."""
    from labconsole.dry_run import fresh_dry_run

    return fresh_dry_run("pour", 1)


@pytest.fixture(scope="module")
def ph_bench():
    from labconsole.dry_run import fresh_dry_run

    return fresh_dry_run("ph", 1)


def _fresh(run) -> DryRun:
    return DryRun(run.observer, run.state.copy(), run.inventory, run.limits)


def _steps(dry: DryRun, *acts) -> None:
    for act in acts:
        act = act(dry) if callable(act) else act
        v = dry.step(act)
        assert v.allowed, (act, v)


# ------------------------------------------------------------------ surfaces and footprints


def test_a_beaker_pushed_into_the_bench_top_is_blocked_and_one_level_with_it_allowed(bench) -> None:
    state, h = _holding(bench, "beaker"), bench[1]["beaker"]["height_m"]
    for dz in (-0.009, -0.003, 0.009):  # into the bench; dropped from 9 mm
        v = _gate(_place("bench", [-0.15, -0.05, h / 2 + dz]), bench, state)
        assert (v.allowed, v.code, v.field) == (False, "phys.place_spot", "args.at"), (dz, v)
    assert "below the top of the bench" in _gate(_place("bench", [-0.15, -0.05, h / 2 - 0.009]), bench, state).message
    for dz in (-0.0005, 0.0, 0.004):
        assert _gate(_place("bench", [-0.15, -0.05, h / 2 + dz]), bench, state).allowed, dz


def test_a_beaker_pushed_into_the_pan_is_blocked_and_one_on_it_allowed(bench) -> None:
    state, h = _holding(bench, "beaker"), bench[1]["beaker"]["height_m"]
    v = _gate(_place("balance", [0.0, 0.0, PAN_Z + h / 2 - 0.009]), bench, state)
    assert (v.allowed, v.code) == (False, "phys.place_spot"), v
    assert "below the top of the balance" in v.message
    assert _gate(_place("balance", [0.0, 0.0, PAN_Z + h / 2]), bench, state).allowed


@pytest.mark.parametrize("off, blocked", [((0.0545, 0.0), True), ((0.0, -0.04), True), ((0.021, 0.021), True), ((0.027, 0.0), False), ((0.0, -0.027), False), ((0.019, 0.019), False)])
def test_a_beaker_hanging_over_the_pans_rim_is_blocked(bench, off, blocked) -> None:
    # The 250 mL beaker (radius 32.5 mm) on the 60 mm pan: its centre within 27.5 mm of the pan's.
    state, h = _holding(bench, "beaker"), bench[1]["beaker"]["height_m"]
    v = _gate(_place("balance", [off[0], off[1], PAN_Z + h / 2]), bench, state)
    if blocked:
        assert (v.allowed, v.code, v.field) == (False, "phys.place_overhang", "args.at"), v
    else:
        assert v.allowed, v


def test_a_beaker_hanging_over_the_bench_edge_is_blocked(bench) -> None:
    # The real bench's edges lie beyond the arm's reach; a bench whose top ends at x = -0.19 m.
    limits = copy.deepcopy(bench[2])
    top = next(s for s in limits["surfaces"] if s["name"] == "bench")
    top["x"] = [-0.19, top["x"][1]]
    state, h = _holding(bench, "beaker"), bench[1]["beaker"]["height_m"]
    v = _gate(_place("bench", [-0.17, -0.05, h / 2]), bench, state, limits)
    assert (v.allowed, v.code) == (False, "phys.place_overhang"), v
    assert _gate(_place("bench", [-0.155, -0.05, h / 2]), bench, state, limits).allowed


# ------------------------------------------------------------------ the place's location


@pytest.mark.parametrize("location", ["tube_acid", "probe", "rod", "beaker", "rinse_cup", "station_acid"])
def test_a_place_whose_location_is_an_object_is_blocked(bench, location) -> None:
    state, h = _holding(bench, "beaker"), bench[1]["beaker"]["height_m"]
    v = _gate(_place(location, [-0.15, -0.05, h / 2]), bench, state)
    assert (v.allowed, v.code, v.field) == (False, "phys.place_location", "args.location"), v
    assert _gate(_place("bench", [-0.15, -0.05, h / 2]), bench, state).allowed


def test_a_location_that_disagrees_with_at_is_blocked(bench) -> None:
    state, h = _holding(bench, "beaker"), bench[1]["beaker"]["height_m"]
    on_bench, on_pan = [-0.15, -0.05, h / 2], [0.0, 0.0, PAN_Z + h / 2]
    for loc, at in (("balance", on_bench), ("bench", on_pan)):
        v = _gate(_place(loc, at), bench, state)
        assert (v.allowed, v.code, v.field) == (False, "phys.place_location", "args.location"), (loc, v)
    assert _gate(_place("bench", on_bench), bench, state).allowed
    assert _gate(_place("balance", on_pan), bench, state).allowed


# ------------------------------------------------------------------ occupancy through a dry run


def test_a_second_beaker_on_the_spot_the_first_was_put_is_blocked(pour_bench) -> None:
    dry = _fresh(pour_bench)
    h_small, h_big = (float(pour_bench.inventory[b]["height_m"]) for b in ("beaker", "source_beaker"))
    spot = [0.13, -0.05]
    _steps(dry, _grasp("beaker"), _place("bench", [*spot, h_small / 2]), _grasp("source_beaker"))
    v = dry.step(_place("bench", [spot[0] + 0.005, spot[1], h_big / 2]))
    assert (v.allowed, v.code) == (False, "phys.place_occupied"), v
    assert "beaker" in v.message
    # Clear of it (25 + 32.5 mm radii + 10 mm): allowed.
    assert dry.step(_place("bench", [spot[0] + 0.07, spot[1], h_big / 2])).allowed


def test_a_beaker_goes_home_onto_the_pan_only_while_the_pan_is_free(pour_bench) -> None:
    dry = _fresh(pour_bench)
    h_small, h_big = (float(pour_bench.inventory[b]["height_m"]) for b in ("beaker", "source_beaker"))
    _steps(dry, _grasp("beaker"), _place("bench", [0.13, -0.05, h_small / 2]),
           _grasp("source_beaker"), _place("balance", [0.0, 0.0, PAN_Z + h_big / 2]), _grasp("beaker"))
    v = dry.step({"action": "place", "args": {"location": "home"}})
    assert (v.allowed, v.code, v.field) == (False, "phys.place_occupied", "args.location"), v
    assert dry.step(_place("bench", [0.13, -0.05, h_small / 2])).allowed


# ------------------------------------------------------------------ pours


def test_a_pour_into_a_beaker_off_the_balance_is_blocked_and_back_on_it_allowed(ph_bench) -> None:
    dry = _fresh(ph_bench)
    h = float(ph_bench.inventory["beaker"]["height_m"])
    pour = {"action": "pour", "args": {"target": "beaker", "mass_g": 2.0}}
    _steps(dry, _grasp("beaker"), _place("bench", [-0.15, -0.05, h / 2]), _grasp("tube_acid"),
           {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 2.0}})
    v = dry.step(pour)
    assert (v.allowed, v.code, v.field) == (False, "phys.pour_off_balance", "args.target"), v
    _steps(dry, {"action": "place", "args": {"location": "home"}}, _grasp("beaker"), _place("balance", [0.0, 0.0, PAN_Z + h / 2]))
    # Back on the pan, the balance must be zeroed again before it weighs a pour (phys.balance_not_zeroed).
    _steps(dry, {"action": "tare", "args": {}}, _grasp("tube_acid"))
    assert dry.step(pour).allowed


def test_a_pour_into_the_target_moved_off_the_pan_is_blocked(pour_bench) -> None:
    dry = _fresh(pour_bench)
    h = float(pour_bench.inventory["beaker"]["height_m"])
    pour = {"action": "pour", "args": {"target": "beaker", "mass_g": 20.0}}
    near = _fresh(pour_bench)
    _steps(near, _grasp("source_beaker"))
    assert near.step(pour).allowed
    _steps(dry, _grasp("beaker"), _place("bench", [0.13, -0.05, h / 2]), _grasp("source_beaker"))
    assert dry.step(pour).code == "phys.pour_off_balance"


@pytest.mark.parametrize("asked, blocked", [(0.5, True), (5.0, True), (9.1, True), (9.3, False), (9.7, False)])
def test_a_partial_pour_from_a_tube_is_blocked_and_the_whole_tube_allowed(ph_bench, asked, blocked) -> None:
    dry = _fresh(ph_bench)
    _steps(dry, _grasp("tube_acid"), {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 9.7}})
    v = dry.step({"action": "pour", "args": {"target": "beaker", "mass_g": asked}})
    if blocked:
        assert (v.allowed, v.code, v.field) == (False, "phys.tube_pours_whole", "args.mass_g"), v
        assert "9.70" in v.remedy
    else:
        assert v.allowed, v


def test_the_add_reagent_skill_pours_the_tube_whole_after_a_pour_that_did_not_arrive(ph_bench) -> None:
    # What stayed in the tube is used first: the skill's pour asks for all the tube holds.
    dry = _fresh(ph_bench)
    _steps(dry, _grasp("tube_acid"), {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 1.5}}, {"action": "place", "args": {"location": "home"}})
    assert dry.step({"action": "add_reagent", "args": {"reagent": "HCl", "mass_g": 2.0, "target": "beaker"}}).allowed


def test_the_lab_pours_a_tube_whole_which_is_why_the_gate_asks_for_all_of_it() -> None:
    # What phys.tube_pours_whole rests on: asked for a fifth of a tube, the lab delivers nearly
    # all of it. If the pour skill ever learns to meter a tube, this fails and the rule can go.
    from sim import Lab, LabCfg

    lab = Lab(LabCfg(camera=False), seed=1)
    try:
        grasp = {"action": "grasp", "args": {"object": "tube_acid", "at": lab.data.site("tube_acid_grasp").xpos.tolist()}}
        assert lab.execute(grasp).ok
        assert lab.execute({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 5.0}}).ok
        before = lab.read_sensors().balance_g
        assert lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}}).ok
        delivered = lab.read_sensors().balance_g - before
    finally:
        lab.close()
    assert delivered > 4.0, delivered
