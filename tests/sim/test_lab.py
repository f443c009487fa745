"""The Lab through its public interface: determinism, instruments, pouring, faults, profile."""

import math

import numpy as np
import pytest

from sim import Lab, LabCfg
from sim.faults import FaultConfig


def _grasp(lab: Lab, obj: str):
    return lab.execute({"action": "grasp", "args": {"object": obj, "at": lab.data.site(f"{obj}_grasp").xpos.tolist()}})


def _script(lab: Lab) -> list:
    """A short pH procedure; returns everything the agent would see."""
    seen = []
    for act in (
        ("grasp", "tube_acid"),
        {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 1.5}},
        {"action": "pour", "args": {"target": "beaker", "mass_g": 1.5}},
        {"action": "place", "args": {"location": "home"}},
        ("grasp", "probe"),
        {"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ec"]}},
    ):
        r = _grasp(lab, act[1]) if isinstance(act, tuple) else lab.execute(act)
        assert r.ok, (act, r.fault, r.message)
        s = lab.read_sensors()
        seen.append((r.feedback, round(r.lab_time_s, 6), s.balance_g, s.ph, s.ec_us_cm))
    return seen


@pytest.fixture(scope="module")
def scripted():
    lab = Lab(LabCfg(camera=False), seed=11)
    return lab, _script(lab)


def test_same_seed_and_actions_give_the_same_readings(scripted):
    _, first = scripted
    assert _script(Lab(LabCfg(camera=False), seed=11)) == first


def test_another_seed_gives_other_noise(scripted):
    _, first = scripted
    assert _script(Lab(LabCfg(camera=False), seed=12)) != first


def test_electrode_settles_within_its_response_time_to_the_calibrated_truth():
    lab = Lab(LabCfg(camera=False), seed=3)
    assert _grasp(lab, "probe").ok
    r = lab.execute({"action": "measure", "args": {"target": "beaker", "quantities": ["ph", "ec"]}})
    assert r.ok and r.feedback["settled"]
    assert 5.0 <= r.feedback["waited_s"] <= 60.0
    truth = lab.truth()["vessels"]["beaker"]
    p = lab.profile
    shown = 7.0 + p.ph_slope_fraction * (truth["ph"] - 7.0) + p.ph_offset
    assert r.feedback["ph"] == pytest.approx(shown, abs=0.03)
    assert r.feedback["ec_us_cm"] == pytest.approx(truth["ec_us_cm"], rel=0.02)


def test_balance_reads_the_poured_mass_within_0_02_g_after_settling(scripted):
    lab, _ = scripted
    lab.execute({"action": "wait", "args": {"duration_s": 5.0}})
    added = lab.truth()["vessels"]["beaker"]["liquid_g"] - lab.profile.sample.make_solution().mass_g
    assert added > 1.0
    assert lab.read_sensors().balance_g == pytest.approx(added, abs=0.02)


@pytest.mark.parametrize("liquid", ["water", "olive_oil", "sucrose_50"])
def test_pour_scenario_conserves_mass_and_the_balance_agrees(liquid):
    lab = Lab(LabCfg(camera=False), scenario=f"pour:{liquid}")
    assert _grasp(lab, "source_beaker").ok
    before = lab.truth()["vessels"]["source_beaker"]["liquid_g"]
    r = lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, "kp": 0.02, "kd": 0.05, "pre_stop_g": 0.0}})
    assert r.ok, r.message
    lab.execute({"action": "wait", "args": {"duration_s": 5.0}})
    t = lab.truth()
    poured, left = t["vessels"]["beaker"]["liquid_g"], t["vessels"]["source_beaker"]["liquid_g"]
    assert poured + left + t["spilled_g"] == pytest.approx(before, abs=1e-9)
    assert poured == pytest.approx(20.0, abs=0.5)
    assert lab.read_sensors().balance_g == pytest.approx(poured + t["pan_spill_g"], abs=0.02)


def test_aggressive_gains_overshoot_and_spill():
    lab = Lab(LabCfg(camera=False), scenario="pour:water")
    assert _grasp(lab, "source_beaker").ok
    r = lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, "kp": 2.0, "kd": 0.2}})
    assert r.ok
    t = lab.truth()
    assert t["vessels"]["beaker"]["liquid_g"] > 25.0 or t["spilled_g"] > 1.0


def test_unreachable_target_is_refused_before_the_arm_moves():
    lab = Lab(LabCfg(camera=False))
    pose = lab.tool_pose()
    assert not lab.reachable([0.0, -0.45, 0.05])
    r = lab.execute({"action": "move_to", "args": {"target": "beaker", "at": [0.0, -0.45, 0.05]}})
    assert (r.ok, r.fault) == (False, "motion.unreachable")
    assert r.feedback["tool_pose"] == pose


def test_driving_the_hand_into_a_dispenser_is_reported_as_a_collision():
    lab = Lab(LabCfg(camera=False))
    assert _grasp(lab, "tube_water").ok
    assert not lab.only_the_arm_moves()  # what the hand holds is stepped, and contacts stop it
    r = lab.execute({"action": "place", "args": {"location": "bench", "at": [-0.08, 0.22, 0.05]}})
    assert (r.ok, r.fault) == (False, "motion.collision")
    assert "station_base" in r.message


def _count_steps(monkeypatch) -> list[int]:
    import mujoco

    calls = [0]
    step = mujoco.mj_step

    def counted(m, d, nstep=1):
        calls[0] += 1
        step(m, d, nstep=nstep)

    monkeypatch.setattr(mujoco, "mj_step", counted)
    return calls


def test_a_free_space_move_while_nothing_else_moves_is_played_back_without_stepping(monkeypatch):
    lab = Lab(LabCfg(camera=False))
    lab.advance(1.0)  # the load cell's running mean catches up with the beaker settling on the pan
    assert lab.only_the_arm_moves()
    steps = _count_steps(monkeypatch)
    goal = np.array([0.1, 0.05, 0.3])
    t0, ticks = lab.t_lab, lab.ticks(1.0)
    lab.actions.motion.move_linear(goal)
    assert steps[0] == 0
    assert float(np.linalg.norm(lab.tcp_pos() - goal)) < 1e-3
    # The clock advanced by whole control ticks of the motion (its duration and the 0.25 s hold).
    assert (lab.t_lab - t0) / lab.control_dt_s == pytest.approx(round((lab.t_lab - t0) / lab.control_dt_s), abs=1e-6)
    assert ticks == 50 and lab.t_lab > t0
    # What it holds goes where the weld keeps it: a grasped tube travels with the hand.
    assert _grasp(lab, "tube_salt").ok
    offset = lab.body_pos("tube_salt") - lab.tcp_pos()
    lab.actions.motion.move_linear(lab.tcp_pos() + np.array([0.05, -0.05, 0.0]))
    assert float(np.linalg.norm(lab.body_pos("tube_salt") - lab.tcp_pos() - offset)) < 2e-3


def test_a_move_while_labware_settles_on_the_pan_is_stepped(monkeypatch):
    lab = Lab(LabCfg(camera=False))
    lab.data.qvel[lab._free_adr["beaker"][1] + 2] = -0.05  # the beaker is still moving
    assert not lab.only_the_arm_moves()
    steps = _count_steps(monkeypatch)
    lab.actions.motion.move_linear(lab.tcp_pos() + np.array([0.0, -0.05, 0.0]))
    assert steps[0] > 0


def _pinch_axis(lab: Lab, point: np.ndarray) -> np.ndarray:
    """The direction the fingers close along for a tool-down grasp at ``point`` (world)."""
    from sim.robot import tool_rotation

    return tool_rotation(0.0, lab.kin.natural_yaw(point))[:, 1]


def test_a_grasp_20_mm_beside_the_rod_across_the_fingers_closes_on_air():
    lab = Lab(LabCfg(camera=False))
    site = lab.data.site("rod_grasp").xpos.copy()
    across = np.cross(_pinch_axis(lab, site), [0.0, 0.0, 1.0])
    r = lab.execute({"action": "grasp", "args": {"object": "rod", "at": (site + 0.02 * across).tolist()}})
    assert (r.ok, r.fault, r.feedback["holding"]) == (False, "grasp.missed", None)
    assert r.feedback["grasp_check"]["opening_m"] < 0.012 - 0.004  # the fingers closed past the rod


def test_a_grasp_20_mm_off_along_the_fingers_still_closes_on_the_rod():
    lab = Lab(LabCfg(camera=False))
    site = lab.data.site("rod_grasp").xpos.copy()
    r = lab.execute({"action": "grasp", "args": {"object": "rod", "at": (site + 0.02 * _pinch_axis(lab, site)).tolist()}})
    assert r.ok, r.message  # one finger meets it first and pushes it to the middle, as on a bench
    assert r.feedback["opening_m"] == pytest.approx(0.012, abs=0.004)


def test_unknown_scenario_names_the_valid_ones():
    with pytest.raises(ValueError, match="ph, phec, pour"):
        Lab(LabCfg(camera=False), scenario="titration")


# -- faults --------------------------------------------------------------------------------------


def test_dropped_object_is_a_dispatch_fault_and_the_gripper_is_empty():
    lab = Lab(LabCfg(camera=False, faults=FaultConfig(triggers={"dropped_object": (1,)})))
    assert _grasp(lab, "tube_water").ok
    r = lab.execute({"action": "move_to", "args": {"target": "beaker"}})
    assert (r.ok, r.fault, r.feedback["holding"]) == (False, "object.dropped", None)
    assert lab.truth()["vessels"]["tube_water"]["pos"][2] < 0.2  # it fell


def test_clogged_dispenser_delivers_nothing_and_the_retry_works():
    lab = Lab(LabCfg(camera=False, faults=FaultConfig(triggers={"clogged_dispenser": (1,)})))
    assert _grasp(lab, "tube_acid").ok
    r = lab.execute({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 2.0}})
    assert (r.ok, r.fault) == (False, "dispenser.clogged")
    assert lab.truth()["vessels"]["tube_acid"]["liquid_g"] == 0.0
    assert lab.execute({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 2.0}}).ok


def test_missing_reading_is_a_dispatch_fault_of_measure():
    lab = Lab(LabCfg(camera=False, faults=FaultConfig(missing_reading_p=1.0)))
    assert _grasp(lab, "probe").ok
    r = lab.execute({"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}})
    assert (r.ok, r.fault) == (False, "meter.no_reading")
    assert lab.read_sensors().balance_g is None


def test_stuck_reading_repeats_the_previous_value_although_the_sample_changed():
    # The first chance to stick is the second measurement (there is nothing to stick to before).
    lab = Lab(LabCfg(camera=False, faults=FaultConfig(triggers={"stuck_reading": (1,)})))
    assert _grasp(lab, "probe").ok
    first = lab.execute({"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}).feedback["ph"]
    lab.vessels["beaker"].solution.add("HCl", molar=0.1, ml=5.0)  # the truth moves; the display does not
    second = lab.execute({"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}).feedback["ph"]
    assert second == first
    assert lab.truth()["vessels"]["beaker"]["ph"] < first - 1.0


def test_meter_drift_moves_the_reading_of_an_unchanged_sample():
    lab = Lab(LabCfg(camera=False, faults=FaultConfig(meter_drift_p=1.0, meter_drift_ph_per_h=2.0)))
    assert _grasp(lab, "probe").ok
    first = lab.execute({"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}).feedback["ph"]
    lab.execute({"action": "wait", "args": {"duration_s": 1800.0}})
    second = lab.execute({"action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}}).feedback["ph"]
    assert second - first == pytest.approx(1.0, abs=0.1)


# -- hidden profile ------------------------------------------------------------------------------


def test_profile_persists_per_lab_id_and_drifts_with_trials(tmp_path):
    lab = Lab(LabCfg(camera=False, lab_id="bench-7", profile_seed=5, profile_dir=tmp_path))
    stocks = {k: b.true_molar for k, b in lab.profile.stocks.items()}
    changes = lab.start_trial(10)
    assert len(changes) == 1 and lab.profile_id == "bench-7:5:t10"
    again = Lab(LabCfg(camera=False, lab_id="bench-7", profile_seed=999, profile_dir=tmp_path))
    assert again.profile_id == "bench-7:5:t10"
    changed = changes[0].field.split(".")[1]
    assert again.profile.stocks[changed].true_molar == changes[0].new != stocks[changed]
    again.reset(seed=1)
    assert again.dispensers[changed].molar == changes[0].new if changed in again.dispensers else True


def test_clone_is_independent():
    lab = Lab(LabCfg(camera=False))
    twin = lab.clone()
    assert _grasp(twin, "probe").ok
    assert lab.holding is None and twin.holding == "probe"
    assert math.isclose(lab.clock(), 0.0)


def test_switching_scenes_in_one_lab_leaves_every_model_the_same_as_at_its_first_reset():
    """One lab runs trial after trial (a session); each scene's model is reused. The arrays the
    bench writes (vessel masses, fill columns, sleep policies, welds) must be as compiled at
    every reset: once, the masses at a scene switch were read off the used model, so the
    sample beaker gained its sample's 50 g and the pour's source beaker 120 g at every switch
    until the physics blew up ~70 mixed trials into a stream."""
    from sim.physics import model_arrays

    lab = Lab(LabCfg(camera=False), seed=5)
    first = {"ph": model_arrays(lab.model)}
    for scenario in ("pour:water", "ph", "pour:water", "ph", "pour:water"):
        # A carried vessel is lightened and a weld written before the lab is reset.
        assert _grasp(lab, "source_beaker" if scenario == "ph" else "beaker").ok
        lab.reset(seed=5, scenario=scenario)
        now = model_arrays(lab.model)
        seen = first.setdefault(scenario, now)
        for name, a in seen.items():
            assert np.array_equal(now[name], a), (scenario, name)


def test_a_used_labs_trial_after_a_scene_switch_reads_as_a_fresh_labs():
    """What the agent sees in trial N of a session is what a fresh process shows for the same
    seed: nothing the earlier trials wrote into the reused models carries over."""
    used = Lab(LabCfg(camera=False), seed=11)
    _script(used)
    used.reset(seed=12, scenario="pour:water")
    used.reset(seed=12, scenario="ph")
    assert _script(used) == _script(Lab(LabCfg(camera=False), seed=12))


def test_rgbd_frame_has_d435_intrinsics_and_metric_depth():
    lab = Lab(LabCfg(camera=True))
    try:
        frame = lab.capture_rgbd()
    except Exception as exc:  # no OpenGL on this machine: nothing to check here
        pytest.skip(f"no offscreen OpenGL: {exc}")
    assert frame.rgb.shape == (480, 640, 3) and frame.depth_m.shape == (480, 640)
    assert frame.fx == pytest.approx(615.0, rel=1e-3) and frame.cx == pytest.approx(319.5)
    # The pixel at the beaker's grasp point sees something about as far as that point.
    p = lab.data.site("beaker_grasp").xpos
    cam = np.linalg.inv(frame.camera_to_base) @ np.array([*p, 1.0])
    u = int(round(frame.cx + frame.fx * cam[0] / -cam[2]))
    v = int(round(frame.cy - frame.fy * cam[1] / -cam[2]))
    assert frame.depth_m[v, u] == pytest.approx(-cam[2], abs=0.05)
    lab.close()


def test_pouring_a_sample_into_another_beaker_carries_its_solutes():
    from sim import labware as lw
    from sim import scene as sc

    scene = sc.SceneCfg(beakers=[lw.beaker_250ml("beaker", (0.0, 0.0)), lw.beaker_250ml("beaker_2", (-0.17, -0.06))])
    lab = Lab(LabCfg(camera=False, scene=scene))
    src = lab.vessels["beaker_2"].solution
    src.add("HCl", molar=0.1, ml=5.0)
    before_ph, k_total = src.ph, src.totals["K"] + lab.vessels["beaker"].solution.totals["K"]
    assert _grasp(lab, "beaker_2").ok
    assert lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, "kp": 0.02, "kd": 0.05}}).ok
    left, got = lab.vessels["beaker_2"].solution, lab.vessels["beaker"].solution
    assert left.ph == pytest.approx(before_ph, abs=1e-6)  # same composition, less of it
    assert left.totals["K"] + got.totals["K"] == pytest.approx(k_total, rel=1e-9)
    assert got.totals["Cl"] > 0  # the acid came along


@pytest.mark.parametrize("tube,reagent", [("tube_nacl", "NaCl"), ("tube_acetic", "acetic_acid"), ("tube_na2hpo4", "Na2HPO4")])
def test_full_shelf_reagents_can_be_dispensed_and_poured(tube, reagent):
    from sim.scene import SceneCfg

    lab = Lab(LabCfg(camera=False, scene=SceneCfg.full_shelf()))
    before = lab.vessels["beaker"].solution.totals
    for act in (None, {"action": "dispense", "args": {"reagent": reagent, "mass_g": 2.0}}, {"action": "pour", "args": {"target": "beaker", "mass_g": 2.0}}, {"action": "place", "args": {"location": "home"}}):
        r = _grasp(lab, tube) if act is None else lab.execute(act)
        assert r.ok, (act, r.fault, r.message)
    after = lab.vessels["beaker"].solution.totals
    element = {"NaCl": "Cl", "acetic_acid": "Acetate", "Na2HPO4": "P"}[reagent]
    assert after.get(element, 0.0) > before.get(element, 0.0)


def test_pouring_a_tube_out_leaves_only_a_wetting_film_and_says_it_is_empty():
    lab = Lab(LabCfg(camera=False))
    assert _grasp(lab, "tube_water").ok
    assert lab.execute({"action": "dispense", "args": {"reagent": "water", "mass_g": 3.0}}).ok
    r = lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 5.0}})  # more than is in it
    assert r.ok and r.feedback["source_empty"] and r.feedback["stopped"] == "dry"
    assert 0.0 < lab.truth()["vessels"]["tube_water"]["liquid_g"] < 0.05


def test_a_drop_in_a_dry_tube_stays_in_it():
    lab = Lab(LabCfg(camera=False))
    assert _grasp(lab, "tube_water").ok
    lab.vessels["tube_water"].stock_g = 0.10  # a dry lip, 0.1 g: capillarity holds it
    before = lab.truth()["vessels"]["beaker"]["liquid_g"]
    assert lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 0.1}}).ok
    assert lab.truth()["vessels"]["beaker"]["liquid_g"] - before < 0.05


def test_place_parks_the_arm_out_of_the_cameras_view():
    lab = Lab(LabCfg(camera=False))
    home = lab.tool_pose()
    assert _grasp(lab, "rod").ok
    r = lab.execute({"action": "place", "args": {"location": "home"}})
    assert r.ok
    assert np.allclose(r.feedback["tool_pose"][:3], home[:3], atol=0.01)
