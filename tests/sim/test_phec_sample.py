"""The pH-EC sample: all four of the paper's targets are reachable with the shelf's reagents."""

from __future__ import annotations

import pytest

from sim import Lab, LabCfg
from sim.profile import STOCK_LABELS, LabProfile
from sim.scenarios import sample_for

MIN_DOSE_G = 0.2  # a 15 mL tube will not pour less (sim.profile's note on the titrants)


def _dose_to(sol, reagent, molar, done, limit_g=20.0, step_g=0.05):
    g = 0.0
    while not done(sol) and g < limit_g:
        sol.add(reagent, molar=molar, g=step_g)
        g += step_g
    return g


@pytest.mark.parametrize("lab_id", ["lab-1", "lab-7"])
@pytest.mark.parametrize("target_ph,target_ec", [(6.0, 200.0), (6.0, 300.0), (9.0, 200.0), (9.0, 300.0)])
def test_every_paper_target_is_reachable_in_doses_a_tube_can_pour(lab_id, target_ph, target_ec):
    profile = LabProfile.generate(lab_id, 0)
    sol = sample_for("phec", profile.sample).make_solution()
    assert sol.ec_us_cm < 170.0, "the sample must start below the lower EC target's band"
    acid = target_ph < sol.ph
    reagent = "HCl" if acid else "NaOH"
    g = _dose_to(sol, reagent, profile.true_molar(reagent), (lambda s: s.ph <= target_ph + 0.1) if acid else (lambda s: s.ph >= target_ph - 0.1))
    assert MIN_DOSE_G <= g < 10.0 and abs(sol.ph - target_ph) <= 0.2
    assert sol.ec_us_cm < target_ec - 30.0, f"EC {sol.ec_us_cm:.0f} after the {reagent}: nothing on the shelf would lower it"
    salt = _dose_to(sol, "KCl", profile.true_molar("KCl"), lambda s: s.ec_us_cm >= target_ec - 10.0)
    assert salt >= MIN_DOSE_G
    assert abs(sol.ec_us_cm - target_ec) <= 30.0 and abs(sol.ph - target_ph) <= 0.2
    assert set(["HCl", "NaOH", "KCl"]) <= set(STOCK_LABELS)


def test_the_phec_lab_hands_out_the_defined_sample_and_ph_keeps_the_labs_own():
    lab = Lab(LabCfg(camera=False), scenario="phec")
    phec = lab.vessels["beaker"].solution
    assert 6.9 < phec.ph < 7.4 and 100 < phec.ec_us_cm < 140
    note = next(i for i in lab.inventory() if i["id"] == "beaker")
    assert note["contents"] == "sample" and note["sample_ml"] == 50.0
    lab.reset(scenario="ph")
    own = lab.profile.sample.make_solution()
    assert lab.vessels["beaker"].solution.ph == pytest.approx(own.ph)
