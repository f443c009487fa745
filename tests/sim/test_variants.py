"""Lab variants: each differs from the bench in its one documented way."""

from __future__ import annotations

import pytest

from sim import Lab, LabCfg
from sim.variants import VARIANTS, variant_cfg


def test_an_unknown_variant_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="known: small_beaker"):
        variant_cfg("flood", LabCfg())


def test_each_variant_changes_what_it_says():
    seen = {}
    for name in VARIANTS:
        lab = Lab(variant_cfg(name, LabCfg(camera=False)))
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
    for lab, _ in seen.values():
        lab.close()
