"""Lab variants: each differs from the bench in its one documented way, and they compose."""

from __future__ import annotations

import pytest

from sim import Lab, LabCfg
from sim.variants import CATALOGUE, VARIANTS, apply_variants, parse_variants, variant_cfg


def test_an_unknown_variant_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="known: small_beaker, sample_mass"):
        variant_cfg("flood", LabCfg())
    with pytest.raises(ValueError, match="unknown lab variant 'flood'"):
        parse_variants("probe_dirty,flood")


def test_two_variants_that_change_the_same_thing_are_refused_together():
    with pytest.raises(ValueError, match="small_beaker and sample_mass both change the sample volume"):
        parse_variants("small_beaker,sample_mass")
    assert parse_variants(" small_beaker , probe_dirty ") == ("small_beaker", "probe_dirty")


def test_each_variant_changes_what_it_says():
    seen = {}
    for name in VARIANTS:
        lab = Lab(variant_cfg(name, LabCfg(camera=False)), scenario=CATALOGUE[name].task)
        sheet = {i["id"]: i for i in lab.inventory()}
        seen[name] = (lab, sheet)
    assert seen["small_beaker"][1]["beaker"]["capacity_ml"] == 100.0 and seen["small_beaker"][1]["beaker"]["sample_ml"] == 88.0
    assert seen["sample_mass"][1]["beaker"]["sample_ml"] == 25.0
    assert seen["tube_low"][1]["station_acid"]["stock_ml"] == 1.0 and seen["tube_low"][1]["station_salt"]["stock_ml"] == 500.0
    lab = seen["out_of_reach"][0]
    assert not lab.reachable(lab.site_pos("tube_acid_grasp")) and lab.reachable(lab.site_pos("tube_base_grasp"))
    assert seen["probe_dirty"][1]["probe"]["clean"] is False
    moved, base = seen["moved_rack"][0].site_pos("tube_acid_grasp"), seen["tube_low"][0].site_pos("tube_acid_grasp")
    assert moved[1] == pytest.approx(base[1] - 0.04, abs=1e-3)
    thick = seen["thick_liquid"][0]
    assert thick.liquid_of(thick.vessels["source_beaker"]).viscosity_mpa_s == pytest.approx(10 * thick.profile.liquids["water"].viscosity_mpa_s, rel=1e-3)
    strong = seen["strong_salt"][0]
    assert strong.dispensers["KCl"].molar == pytest.approx(2 * strong.profile.true_molar("KCl"))
    assert seen["balance_untared"][0].read_sensors().balance_g > 30.0  # the empty 100 mL beaker's 38 g
    off = seen["beaker_off_mark"]
    assert off[1]["beaker"]["location"] == "balance" and off[0].body_pos("beaker")[:2].tolist() != [0.0, 0.0]
    for lab, _ in seen.values():
        lab.close()


def test_every_variant_bench_keeps_spare_beakers_and_bottles_and_they_start_empty():
    lab = Lab(apply_variants(("moved_rack",), LabCfg(camera=False)))
    sheet = {i["id"]: i for i in lab.inventory()}
    assert sheet["spare_beaker_400"]["contents"] == "empty" and lab.vessels["spare_beaker_400"].liquid_g == 0.0
    assert sheet["spare_beaker_50"]["capacity_ml"] == 50.0
    assert {i["reagent"] for i in sheet.values() if i["kind"] == "spare_bottle"} == {"HCl", "NaOH", "KCl"}
    assert sheet["beaker"]["contents"] == "sample"
    lab.close()
    plain = {i["id"] for i in Lab(LabCfg(camera=False)).inventory()}
    assert "spare_beaker_400" not in plain and "spare_acid" not in plain


def test_composed_variants_each_keep_their_change():
    lab = Lab(apply_variants(("out_of_reach", "moved_rack", "probe_dirty"), LabCfg(camera=False)))
    sheet = {i["id"]: i for i in lab.inventory()}
    assert sheet["probe"]["clean"] is False
    assert not lab.reachable(lab.site_pos("tube_acid_grasp"))  # still out of reach, rack moved or not
    assert lab.site_pos("tube_base_grasp")[1] == pytest.approx(0.12 - 0.04, abs=1e-3)
    lab.close()


def _tube_grasp(lab: Lab, force_n: float):
    return lab.execute({"action": "grasp", "args": {"object": "tube_acid", "at": lab.site_pos("tube_acid_grasp").tolist(), "force_n": force_n}})


def test_the_wet_tube_slips_from_the_usual_grip_and_a_hard_one_within_the_datasheet_holds_its_pour():
    from sim.grasp import MAX_GRIP_FORCE_N

    lab = Lab(variant_cfg("wet_tube", LabCfg(camera=False)), seed=0)
    assert lab.model.geom("tube_acid_geom").friction[0] == pytest.approx(0.006)
    assert lab.model.geom("tube_base_geom").friction[0] == pytest.approx(1.0)  # only the HCl tube is wet
    r = _tube_grasp(lab, 5.0)  # what the planner closes a tube with
    assert (r.ok, r.fault, r.feedback.get("slipped")) == (False, "grasp.slipped", "tube_acid")
    lab.close()
    lab = Lab(variant_cfg("wet_tube", LabCfg(camera=False)), seed=0)
    assert 25.0 <= MAX_GRIP_FORCE_N
    for act in ({"action": "dispense", "args": {"reagent": "HCl", "mass_g": 3.7}},
                {"action": "pour", "args": {"target": "beaker", "mass_g": 3.7, "kp": 2.0, "kd": 0.2, "pre_stop_g": 0.0}},
                {"action": "place", "args": {"location": "home"}}):
        if act["action"] == "dispense":
            assert _tube_grasp(lab, 25.0).ok
        r = lab.execute(act)
        assert r.ok, (act["action"], r.fault, r.message)
    lab.close()
