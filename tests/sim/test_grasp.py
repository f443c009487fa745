"""Friction grasps: the pads hold by friction, a grasp is checked after closing, and a slip or a
drop is detected, refused and reported the way a bench tells it."""

import mujoco
import numpy as np
import pytest

from sim import Lab, LabCfg
from sim import labware as lw
from sim.grasp import GripCfg
from sim.scene import SceneCfg, compile_scene


def _two_beakers(sample_ml: float = 240.0) -> Lab:
    """The bench with a second 250 mL beaker (the sample, ``sample_ml``) beside the balance's."""
    scene = SceneCfg(beakers=[lw.beaker_250ml("beaker", (0.0, 0.0)), lw.beaker_250ml("beaker_2", (-0.17, -0.06))])
    return Lab(LabCfg(camera=False, scene=scene, sample_water_ml=sample_ml), seed=2)


def _grasp(lab: Lab, obj: str, force_n: float | None = None):
    args = {"object": obj, "at": lab.site_pos(f"{obj}_grasp").tolist()}
    if force_n is not None:
        args["force_n"] = force_n
    return lab.execute({"action": "grasp", "args": args})


def test_no_weld_remains_in_the_lab_of_a_trial():
    model, _ = compile_scene(SceneCfg())
    kinds = [(model.equality(i).name, mujoco.mjtEq(model.eq_type[i]).name) for i in range(model.neq)]
    assert kinds == [("panda/finger_coupling", "mjEQ_JOINT")]  # the fingers mimic each other, nothing welds
    reference, _ = compile_scene(SceneCfg(grip=GripCfg.weld_reference()))
    assert sum(reference.eq_type == mujoco.mjtEq.mjEQ_WELD) == len(SceneCfg().graspables())  # bench grasp's reference only


def test_the_pads_carry_and_pour_the_filled_250_ml_sample_beaker():
    lab = _two_beakers()
    mass_g = lab.model.body_mass[lab.model.body("beaker_2").id] * 1000
    assert mass_g >= 300.0
    r = _grasp(lab, "beaker_2", force_n=28.0)
    assert r.ok, r.message
    assert r.feedback["opening_m"] == pytest.approx(0.065, abs=0.004)
    before = lab.truth()["vessels"]["beaker"]["liquid_g"]
    r = lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, "kp": 0.02, "kd": 0.05}})
    assert r.ok, r.message
    assert lab.holding == "beaker_2" and lab.hand.slip_feedback()["slip_mm"] < 6.0
    assert lab.truth()["vessels"]["beaker"]["liquid_g"] - before == pytest.approx(20.0, abs=0.5)
    assert lab.execute({"action": "place", "args": {"location": "home"}}).ok
    assert lab.holding is None and lab.body_pos("beaker_2")[2] == pytest.approx(0.0475, abs=0.003)


def test_the_mass_of_a_held_vessel_follows_what_it_pours():
    lab = _two_beakers()
    bid = lab.model.body("beaker_2").id
    assert _grasp(lab, "beaker_2", force_n=28.0).ok
    held = lab.model.body_mass[bid]
    assert lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, "kp": 0.02, "kd": 0.05}}).ok
    assert held - lab.model.body_mass[bid] == pytest.approx(0.020, abs=0.002)  # no 70 g cap, no frozen mass


def test_too_little_force_lets_the_filled_beaker_go_and_the_skill_fails_with_the_reason():
    lab = _two_beakers()
    r = _grasp(lab, "beaker_2", force_n=1.0)  # 300 g needs ~1.5 N a pad just to hang; a carry needs more
    if r.ok:
        r = lab.execute({"action": "move_to", "args": {"target": "beaker"}})
    assert (r.ok, r.fault) in ((False, "grasp.slipped"), (False, "object.dropped"))
    if r.fault == "object.dropped":
        assert r.feedback["holding"] is None and r.feedback["dropped"] == "beaker_2"
        assert r.feedback["opening_m"] < 0.065 - 0.004  # the fingers closed on air: how a bench tells a drop
        assert lab.truth()["spilled_g"] > 200.0  # a falling open beaker loses what it held
    else:
        assert r.feedback["holding"] == "beaker_2" and r.feedback["slip_mm"] > 6.0


def test_a_slip_in_the_hand_stops_the_motion_and_is_refused_with_what_the_hand_measured():
    lab = _two_beakers()
    assert _grasp(lab, "beaker_2", force_n=5.0).ok  # holds it hanging, not turned about the pinch axis
    r = lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, "kp": 0.02, "kd": 0.05}})
    assert (r.ok, r.fault) in ((False, "grasp.slipped"), (False, "object.dropped")), r.message
    if r.fault == "grasp.slipped":
        assert r.feedback["slipped"] == "beaker_2" and r.feedback["grip_force_n"] == 5.0
        assert r.feedback["slip_mm"] > 6.0 or r.feedback["turned_deg"] > 8.0


def test_a_grasp_that_closes_on_air_fails_its_check_and_leaves_the_hand_open():
    from sim.robot import tool_rotation

    lab = Lab(LabCfg(camera=False))
    site = lab.site_pos("tube_base_grasp")
    across = np.cross(tool_rotation(0.0, lab.kin.natural_yaw(site))[:, 1], [0.0, 0.0, 1.0])
    at = site + 0.025 * across  # 25 mm beside the tube, across the fingers: they close past it
    r = lab.execute({"action": "grasp", "args": {"object": "tube_base", "at": at.tolist()}})
    assert (r.ok, r.fault, r.feedback["holding"]) == (False, "grasp.missed", None)
    check = r.feedback["grasp_check"]
    assert check["opening_m"] < check["expected_m"] - 0.004 and not (check["left_pad"] and check["right_pad"])
    assert lab.tcp_pos()[2] > 0.25 and lab.hand.opening_m() > 0.07  # the arm moved on only after opening


def test_the_grip_force_is_range_checked():
    lab = Lab(LabCfg(camera=False))
    for bad in (0.0, -3.0, 71.0, float("nan")):
        r = _grasp(lab, "rod", force_n=bad)
        assert (r.ok, r.fault) == (False, "action.bad_args"), bad


def test_the_inventory_gives_tares_and_the_limits_give_the_grippers_datasheet():
    lab = Lab(LabCfg(camera=False))
    sheet = {i["id"]: i for i in lab.inventory()}
    assert sheet["beaker"]["mass_g"] == 62.0 and sheet["tube_acid"]["mass_g"] == 6.0 and sheet["probe"]["mass_g"] == 40.0
    gripper = lab.robot_limits()["gripper"]
    assert gripper["max_force_n"] == 70.0 and 0 < gripper["pad_friction"] <= 1.0


def _tilted_tube(monkeypatch: pytest.MonkeyPatch, held_step_max_rad: float | None) -> tuple[float, float]:
    """The acid tube grasped at its planned 5 N and turned through a pour's 90 degree tilt and
    back at the pour's fastest wrist speed (bench grasp's tilt): its largest move in the hand, mm,
    and the physics step after it, s."""
    import sim.physics
    from labconsole.benchmarks.grasp import _tilt_slip_mm

    if held_step_max_rad is not None:
        monkeypatch.setattr(sim.physics, "HELD_STEP_MAX_RAD", held_step_max_rad)
    lab = Lab(LabCfg(camera=False), seed=0, scenario="ph")
    assert _grasp(lab, "tube_acid", 5.0).ok
    return _tilt_slip_mm(lab, "tube_acid"), lab.model.opt.timestep


def test_a_fast_turn_of_a_held_tube_is_stepped_finer_and_leaves_it_where_it_was_held(monkeypatch):
    slip_mm, step_after = _tilted_tube(monkeypatch, None)
    assert slip_mm < 1.0
    assert step_after == pytest.approx(0.004)  # the finer steps are the turn's only
    # Without them (every tick at the 4 ms step) the same turn leaves the tube ~1.8 mm down the
    # pads: the integration's drift, not the grip's.
    coarse_mm, _ = _tilted_tube(monkeypatch, float("inf"))
    assert coarse_mm > 1.5
