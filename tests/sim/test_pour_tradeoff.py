"""Pouring speed against overshoot is a real trade-off: gains, an approach tilt and what the
balance measured of the flow (the pour's feedback) are what a method can learn from."""

from __future__ import annotations

import pytest

from sim import Lab, LabCfg


@pytest.fixture(scope="module")
def lab():
    lab = Lab(LabCfg(camera=False), scenario="pour:water")
    yield lab
    lab.close()


_done: dict = {}


def _pour(lab, liquid, **gains):
    key = (liquid, tuple(sorted(gains.items())))
    if key not in _done:
        _done[key] = _pour_once(lab, liquid, **gains)
    return _done[key]


def _pour_once(lab, liquid, **gains):
    lab.reset(seed=1, scenario=f"pour:{liquid}")
    assert lab.execute({"action": "grasp", "args": {"object": "source_beaker", "at": lab.site_pos("source_beaker_grasp").tolist()}}).ok
    r = lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 20.0, **gains}})
    assert r.ok, r.message
    lab.execute({"action": "place", "args": {"location": "home"}})
    lab.execute({"action": "wait", "args": {"duration_s": 3.0}})
    return lab.truth()["vessels"]["beaker"]["liquid_g"] - 20.0, r.feedback


def test_gentle_gains_are_accurate_but_slow_and_fast_gains_overshoot(lab):
    err_slow, fb_slow = _pour(lab, "water", kp=0.02, kd=0.05)
    err_fast, fb_fast = _pour(lab, "water", kp=0.03, kd=0.02)
    assert abs(err_slow) < 0.1 and fb_slow["pour_s"] > 15.0
    assert err_fast > 1.0 and fb_fast["pour_s"] < 6.0
    assert fb_fast["flow_peak_g_s"] > fb_slow["flow_peak_g_s"]
    assert fb_fast["overrun_g"] > 1.0, "the balance saw what arrived after the wrist turned back"


def test_an_approach_tilt_below_the_measured_onset_pours_faster_at_the_same_accuracy(lab):
    _, fb = _pour(lab, "water", kp=0.02, kd=0.05)
    onset = fb["onset_tilt_rad"]
    assert 0.9 < onset < 1.5
    err, fb_fast = _pour(lab, "water", kp=0.01, kd=0.02, approach_tilt_rad=round(onset - 0.15, 2))
    assert abs(err) < 0.1 and fb_fast["pour_s"] < fb["pour_s"] - 4.0


@pytest.mark.slow
def test_liquids_pour_differently(lab):
    runs = {liq: _pour(lab, liq, kp=0.02, kd=0.02) for liq in ("water", "olive_oil")}
    (e_w, fb_w), (e_o, fb_o) = runs["water"], runs["olive_oil"]
    assert fb_w["flow_peak_g_s"] != pytest.approx(fb_o["flow_peak_g_s"], rel=0.05)
    assert (e_w, fb_w["pour_s"]) != pytest.approx((e_o, fb_o["pour_s"]), rel=0.05)


def test_adaptive_pd_re_places_its_gains_on_the_flow_it_measures_and_stays_accurate(lab):
    # With the weld it also poured faster than its starting gains (18.8 vs 21.3 s); held by the
    # pads the source follows the wrist's tilt without the weld's 40 ms lag, the onset surge is
    # steeper (a 50 g/s peak, 37 with the weld), the fitted gain higher and the re-placed gains
    # slower: 23.4 vs 22.1 s (docs/simulator.md, grasps).
    _, fb_fixed = _pour(lab, "water", kp=0.02, kd=0.05)
    err, fb = _pour(lab, "water", kp=0.02, kd=0.05, adapt=True)
    assert fb["flow_gain_g_s_rad"] > 0 and (fb["adapted_kp"], fb["adapted_kd"]) != (0.02, 0.05)
    assert fb["adapted_kp"] == pytest.approx(fb["adapted_kd"] * 1.0 / (2 * 0.3) / 4.0, abs=1e-5)  # the design's placement
    assert abs(err) < 0.1 and fb["pour_s"] < 1.2 * fb_fixed["pour_s"]
    assert "adapted_kp" not in fb_fixed and fb_fixed["flow_gain_g_s_rad"] > 0, "every pour fits the flow gain; only adaptive PD uses it"


def test_a_short_drain_hold_saves_time_and_says_what_dripped(lab):
    _, fb_long = _pour(lab, "water", kp=0.02, kd=0.05)
    _, fb_short = _pour(lab, "water", kp=0.02, kd=0.05, drain_s=0.6)
    assert fb_long["drip_g"] is not None and abs(fb_long["drip_g"]) < 0.05
    assert fb_short["pour_s"] < fb_long["pour_s"] - 0.5 and fb_short["drain_s"] == 0.6


def test_the_onset_is_where_the_flow_left_the_lip_however_fast_the_wrist_crossed_it(lab):
    """The balance sees the first liquid late; the reported onset is the tilt one flow latency
    earlier, so a wrist crossing at 0.8 rad/s (kp x 40 g) reports what one at 0.4 rad/s does."""
    lab.reset(seed=1, scenario="pour:water")
    assert lab.execute({"action": "grasp", "args": {"object": "source_beaker", "at": lab.site_pos("source_beaker_grasp").tolist()}}).ok
    fast = lab.execute({"action": "pour", "args": {"target": "beaker", "mass_g": 40.0, "kp": 0.02, "kd": 0.05}}).feedback
    _, slow = _pour(lab, "water", kp=0.02, kd=0.05)
    assert abs(fast["onset_tilt_rad"] - slow["onset_tilt_rad"]) < 0.03
