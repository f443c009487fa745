"""The Observer on rendered scenes (pose error, identification under noise, light and occlusion)
and its transactional state update."""

from __future__ import annotations

import numpy as np
import pytest

from agents.perception.catalogue import DEFAULT_CATALOGUE, catalogue_for
from agents.perception.observer import STALE_FACTOR, Observer
from agents.perception.detect import detect
from labconsole.benchmarks.observer import make_scene, project, score
from tests.agents.conftest import INVENTORY


def _detect(frame, catalogue=DEFAULT_CATALOGUE, **kw):
    return detect(frame.rgb, frame.depth_m, frame.fx, frame.fy, frame.cx, frame.cy, frame.camera_to_base, catalogue, **kw)


def _scores(lab, condition, seeds):
    out = []
    for seed in seeds:
        sc = make_scene(lab, condition, seed)
        out += list(score(_detect(sc.frame), sc.truth).values())
    return out


def test_every_graspable_object_is_found_within_3_mm_on_displaced_scenes(sim_lab):
    results = _scores(sim_lab, "nominal", range(3))
    assert all(r["status"] == "identified" for r in results), results
    assert max(r["error_mm"] for r in results) < 3.0
    assert min(r["confidence"] for r in results) > 0.9


@pytest.mark.parametrize("condition", ["dim", "bright", "warm"])
def test_identification_survives_a_change_of_light(sim_lab, condition):
    results = _scores(sim_lab, condition, range(2))
    assert all(r["status"] == "identified" for r in results), results


def test_depth_noise_keeps_the_pose_error_within_the_grasp_tolerance(sim_lab):
    results = _scores(sim_lab, "noise", range(2))
    assert all(r["status"] == "identified" for r in results)
    assert np.percentile([r["error_mm"] for r in results], 95) < 5.0


def test_partial_occlusion_loses_some_objects_but_never_names_the_wrong_one(sim_lab):
    results = _scores(sim_lab, "occlusion", range(4))
    found = [r for r in results if r["status"] == "identified"]
    assert len(found) / len(results) >= 0.85
    assert not [r for r in results if r["status"] == "wrong" and r["confidence"] >= 0.5]


def test_a_fiducial_tag_names_its_object_when_colours_would_mislead(sim_lab):
    from agents.perception.fiducials import DEFAULT_TAG_MAP, marker_image

    sc = make_scene(sim_lab, "nominal", 0)
    frame = sc.frame
    rgb = frame.rgb.copy()
    # The beaker's side, facing the camera: paste its tag there (what sim would texture).
    beaker_id = next(k for k, v in DEFAULT_TAG_MAP.items() if v == "beaker")
    centre = sim_lab.data.xpos[sim_lab.model.body("beaker").id] - np.array([0.0, 0.0325, 0.0])
    col, row = project(frame, centre[None, :])[0].round().astype(int)
    tag = marker_image(beaker_id, 36)
    h = tag.shape[0] // 2
    rgb[row - h : row + h, col - h : col + h] = tag[: 2 * h, : 2 * h, None]
    # A catalogue whose beaker colour is wrong: appearance alone would not trust it.
    wrong = {**DEFAULT_CATALOGUE, "beaker": DEFAULT_CATALOGUE["beaker"].__class__("beaker", (200, 40, 40), 0.14, 0.065)}
    tagged = {d.id: d for d in _detect(frame.__class__(**{**frame.__dict__, "rgb": rgb}), wrong, fiducials=True)}
    assert tagged["beaker"].source == "fiducial" and tagged["beaker"].confidence > 0.9
    assert np.linalg.norm(tagged["beaker"].grasp_point - sc.truth["beaker"]) < 0.005


def test_the_catalogue_takes_sizes_from_the_inventory_sheet():
    sheet = [{"id": "beaker", "kind": "beaker", "radius_m": 0.025, "height_m": 0.07, "location": "balance"}, {"id": "source_beaker", "kind": "beaker", "radius_m": 0.0325, "height_m": 0.095, "location": "bench"}]
    cat = catalogue_for(sheet)
    assert cat["beaker"].height_m == pytest.approx(0.115) and cat["beaker"].width_m == pytest.approx(0.05)
    assert cat["source_beaker"].height_m == pytest.approx(0.095) and cat["source_beaker"].rgb == DEFAULT_CATALOGUE["beaker"].rgb


def test_initial_state_comes_from_the_camera_with_a_confidence_per_object(sim_lab):
    sim_lab.reset(seed=3, scenario="ph")
    obs = Observer(sim_lab.inventory())
    state = obs.initial_state(sim_lab.capture_rgbd(), sim_lab.read_sensors())
    for name in ("beaker", "tube_acid", "probe", "rod"):
        obj = state.E[name]
        truth = sim_lab.data.site(f"{name}_grasp").xpos
        assert obj.confidence > 0.9 and np.linalg.norm(np.array(obj.pose[:3]) - truth) < 0.003


# --------------------------------------------------------------------------- U(s, a, y)


class _Readings:
    def __init__(self, balance_g=0.0, ph=None, ec=None, t=1.0):
        self.balance_g, self.balance_stable, self.ph, self.ec_us_cm, self.t_lab = balance_g, True, ph, ec, t


def _observer():
    return Observer(INVENTORY)


def _holding(state, obj, grams=None):
    state.A.holding, state.A.gripper = obj, "closed"
    state.E[obj].location = "gripper"
    if grams is not None:
        state.E[obj].liquid_mass_g = grams
    return state


def test_a_faulted_grasp_leaves_the_state_as_it_was(state):
    before = state.to_dict()
    new = _observer().update(state, {"action": "grasp", "args": {"object": "tube_acid"}}, False, {"gripper": "open", "holding": None}, "grasp.missed", _Readings())
    assert state.to_dict() == before, "the input state is never modified"
    assert new.O.last_fault == "grasp.missed"
    assert new.E == state.E and new.A.holding is None and new.additions == state.additions


def test_a_faulted_pour_with_nothing_on_the_balance_adds_nothing(state):
    _holding(state, "tube_acid", 1.0)
    new = _observer().update(state, {"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}}, False, {"holding": "tube_acid", "balance_g": 0.0}, "motion.collision", _Readings(0.0))
    assert new.additions == [] and new.E["tube_acid"].liquid_mass_g == 1.0 and new.E["beaker"].liquid_mass_g == 50.0
    assert new.E["beaker"].stirred_since_addition


def test_a_pour_stopped_half_way_records_what_the_balance_measured(state):
    _holding(state, "tube_acid", 1.0)
    new = _observer().update(state, {"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}}, False, {"holding": "tube_acid", "balance_g": 0.4}, "motion.collision", _Readings(0.4))
    assert [a.mass_g for a in new.additions] == [0.4]
    assert new.E["tube_acid"].liquid_mass_g == pytest.approx(0.6)


def test_a_pour_that_delivered_nothing_is_no_addition_and_the_tube_keeps_its_liquid(state):
    _holding(state, "tube_acid", 0.2)
    new = _observer().update(state, {"action": "pour", "args": {"target": "beaker", "mass_g": 0.2}}, True, {"holding": "tube_acid", "balance_g": 0.01}, None, _Readings(0.01))
    assert new.additions == [] and new.E["tube_acid"].liquid_mass_g == 0.2
    assert new.pours[-1]["delivered_g"] == pytest.approx(0.01)
    assert new.E["beaker"].stirred_since_addition, "nothing arrived: nothing to stir in"


def test_a_pour_records_what_arrived_not_what_was_asked(state):
    _holding(state, "tube_acid", 1.0)
    new = _observer().update(state, {"action": "pour", "args": {"target": "beaker", "mass_g": 1.0}}, True, {"holding": "tube_acid", "balance_g": 0.93}, None, _Readings(0.93))
    assert new.additions[-1].mass_g == pytest.approx(0.93) and new.additions[-1].requested_g == 1.0
    assert new.E["beaker"].liquid_mass_g == pytest.approx(50.93) and not new.E["beaker"].stirred_since_addition


def test_feedback_the_observer_cannot_apply_keeps_the_old_state_and_says_why(state):
    _holding(state, "probe")
    before = state.copy()
    new = _observer().update(state, {"action": "measure", "args": {"target": "no_such_vessel", "quantities": ["ph"]}}, True, {"holding": "probe", "ph": 6.1}, None, _Readings())
    assert new.readings == before.readings and new.E["beaker"] == before.E["beaker"]
    assert new.O.last_fault.startswith("observer.unapplied")


def test_an_object_that_left_the_hand_without_a_place_is_no_longer_located(state):
    _holding(state, "tube_acid", 2.0)
    new = _observer().update(state, {"action": "move_to", "args": {"target": "beaker"}}, False, {"holding": None, "gripper": "open", "dropped": "tube_acid"}, "object.dropped", _Readings())
    tube = new.E["tube_acid"]
    assert new.A.holding is None and tube.confidence == 0.0 and tube.liquid_mass_g == 0.0


def test_an_object_the_camera_no_longer_sees_loses_confidence(sim_lab):
    sim_lab.reset(seed=1, scenario="ph")
    obs = Observer(sim_lab.inventory())
    state = obs.initial_state(sim_lab.capture_rgbd(), sim_lab.read_sensors())
    frame = sim_lab.capture_rgbd()
    conf = state.E["rod"].confidence
    blank = frame.__class__(**{**frame.__dict__, "depth_m": np.zeros_like(frame.depth_m)})
    obs.refresh(state, blank)
    assert state.E["rod"].confidence == pytest.approx(conf * STALE_FACTOR, abs=1e-3)
    assert state.E["rod"].pose is not None
