"""What a bench offers besides the arm: spare bottles and a lab assistant (sim/bench_services.py),
and a tare that waits for a stable reading."""

from __future__ import annotations

import pytest

from sim import Lab, LabCfg
from sim.variants import apply_variants


@pytest.fixture(scope="module")
def low_lab():
    lab = Lab(apply_variants(("tube_low", "out_of_reach"), LabCfg(camera=False)))
    yield lab
    lab.close()


def _do(lab: Lab, name: str, **args):
    return lab.execute({"action": name, "args": args})


def test_the_spare_bottle_refills_a_low_station_once_and_only_with_an_empty_hand(low_lab):
    low_lab.reset(seed=1)
    assert low_lab.stock_left_ml["NaOH"] == 1.0
    grasped = _do(low_lab, "grasp", object="rod", at=low_lab.site_pos("rod_grasp").tolist())
    assert grasped.ok
    full = _do(low_lab, "swap_bottle", target="station_base")
    assert not full.ok and full.fault == "gripper.full"
    assert _do(low_lab, "place", location="home").ok
    swapped = _do(low_lab, "swap_bottle", target="station_base")
    assert swapped.ok and swapped.feedback["stock_ml"] == 500.0 and swapped.lab_time_s >= 39.9
    again = _do(low_lab, "swap_bottle", target="station_base")
    assert not again.ok and again.fault == "swap.no_spare"
    inventory = {i["id"]: i for i in low_lab.inventory()}
    assert inventory["spare_base"]["stock_ml"] == 0.0 and inventory["station_base"]["stock_ml"] == 500.0


def test_a_station_beyond_reach_cannot_have_its_bottle_swapped_by_the_arm(low_lab):
    low_lab.reset(seed=1)
    out = _do(low_lab, "swap_bottle", target="station_acid")
    assert not out.ok and out.fault == "motion.unreachable"


def test_the_lab_assistant_puts_a_station_back_in_reach_and_the_next_reset_undoes_it(low_lab):
    low_lab.reset(seed=1)
    assert not low_lab.reachable(low_lab.site_pos("tube_acid_grasp"))
    out = _do(low_lab, "request_assistance", request="move_into_reach", target="station_acid", reason="the acid tube is out of reach")
    assert out.ok and out.feedback["moved"] == {"station_acid": [-0.2, 0.22], "tube_acid": [-0.2, 0.12]} and out.lab_time_s >= 119.9
    assert low_lab.reachable(low_lab.site_pos("tube_acid_grasp"))
    assert low_lab.site_pos("station_acid_nozzle")[:2].tolist() == pytest.approx([-0.2, 0.16])
    # Back home means the new place now.
    assert _do(low_lab, "grasp", object="tube_acid", at=low_lab.site_pos("tube_acid_grasp").tolist()).ok
    assert _do(low_lab, "place", location="home").ok
    assert low_lab.body_pos("tube_acid")[:2].tolist() == pytest.approx([-0.2, 0.12], abs=0.005)
    low_lab.reset(seed=2)
    assert low_lab.site_pos("station_acid_nozzle")[:2].tolist() == pytest.approx([-0.58, -0.24])


def test_the_lab_assistant_refuses_what_the_bench_does_not_support(low_lab):
    low_lab.reset(seed=1)
    assert _do(low_lab, "request_assistance", request="make_coffee", target="station_acid", reason="tired of pouring").fault == "assist.unsupported"
    assert _do(low_lab, "request_assistance", request="move_into_reach", target="beaker", reason="please move it").fault == "assist.no_place"
    replaced = _do(low_lab, "request_assistance", request="replace_bottle", target="station_acid", reason="the acid bottle is empty")
    assert replaced.ok and low_lab.stock_left_ml["HCl"] == 500.0


def test_a_tare_zeroes_the_load_on_the_pan_once_the_reading_is_stable():
    lab = Lab(apply_variants(("balance_untared",), LabCfg(camera=False)), scenario="pour")
    try:
        assert lab.read_sensors().balance_g == pytest.approx(38.0, abs=0.05)
        out = _do(lab, "tare")
        assert out.ok and out.lab_time_s >= 1.5
        assert abs(lab.read_sensors().balance_g) <= 0.02
    finally:
        lab.close()
