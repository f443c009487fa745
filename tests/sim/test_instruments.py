"""Instrument models: lag, noise, quantisation, stability, calibration, carry-over, faults."""

import math

import numpy as np
import pytest

from sim.balance import Balance, BalanceSpec, stream_impact_g
from sim.instruments import Dispenser, MeterSpec, WaterQualityMeter
from sim.lag import t95_to_tau

DT = 0.002  # a 500 Hz physics step, s


def _run_balance(b, load_g, seconds):
    for _ in range(round(seconds / DT)):
        r = b.step(load_g, DT)
    return r


# -- balance -----------------------------------------------------------------------------------


def test_balance_settles_on_load_within_repeatability_and_flags_stable():
    b = Balance(np.random.default_rng(0))
    r = _run_balance(b, 25.3456, 4.0)
    assert r.stable and not r.overloaded
    assert r.value_g == pytest.approx(25.35, abs=0.011)


def test_balance_reading_is_quantised_to_0_01_g():
    b = Balance(np.random.default_rng(1))
    r = _run_balance(b, 12.3456, 3.0)
    assert abs(r.value_g * 100 - round(r.value_g * 100)) < 1e-6


def test_balance_lags_first_order_with_tau_from_spec():
    spec = BalanceSpec(lag_tau_s=0.5, repeatability_g=0.0, display_interval_s=DT)
    b = Balance(np.random.default_rng(2), spec)
    r = _run_balance(b, 100.0, 0.5)
    assert r.value_g == pytest.approx(100 * (1 - math.exp(-1)), abs=0.02)
    assert not r.stable


def test_balance_is_not_stable_while_load_changes():
    b = Balance(np.random.default_rng(3))
    for i in range(2000):  # a steady pour of 5 g/s
        r = b.step(5.0 * i * DT, DT)
    assert not r.stable


def test_balance_tare_zeroes_display():
    b = Balance(np.random.default_rng(4))
    _run_balance(b, 80.0, 3.0)
    b.tare()
    r = _run_balance(b, 80.0, 2.0)
    assert r.value_g == pytest.approx(0.0, abs=0.011)
    r = _run_balance(b, 90.0, 4.0)
    assert r.value_g == pytest.approx(10.0, abs=0.011)


def test_balance_overload_above_capacity():
    b = Balance(np.random.default_rng(5))
    r = _run_balance(b, 700.0, 3.0)
    assert r.overloaded and r.value_g is None and not r.stable


def test_balance_repeatability_within_10_mg():
    values = []
    for seed in range(20):
        b = Balance(np.random.default_rng(seed))
        values.append(_run_balance(b, 50.0, 5.0).value_g)
    assert max(values) - min(values) <= 0.02 + 1e-9
    assert all(abs(v - 50.0) <= 0.01 + 1e-9 for v in values)


def test_balance_dosing_mode_responds_faster():
    normal = Balance(np.random.default_rng(6), BalanceSpec(repeatability_g=0.0))
    dosing = Balance(np.random.default_rng(6), BalanceSpec(repeatability_g=0.0))
    dosing.set_filter_mode("dosing")
    assert _run_balance(dosing, 10.0, 0.2).value_g > _run_balance(normal, 10.0, 0.2).value_g + 1


def test_balance_is_deterministic_given_seed():
    a, b = Balance(np.random.default_rng(7)), Balance(np.random.default_rng(7))
    ra = [a.step(20.0, DT).value_g for _ in range(1000)]
    rb = [b.step(20.0, DT).value_g for _ in range(1000)]
    assert ra == rb


def test_stream_impact_of_a_10_g_per_s_stream_from_10_cm():
    # mdot * sqrt(2 g h) / g = 10 g/s * 1.4 m/s / 9.81 m/s2 = 1.43 g
    assert stream_impact_g(10.0, 0.10) == pytest.approx(1.428, abs=0.002)
    assert stream_impact_g(0.0, 0.1) == 0.0


# -- meter -------------------------------------------------------------------------------------


def _run_meter(m, ph, ec, seconds, dt=0.05):
    for _ in range(round(seconds / dt)):
        r = m.step(dt, ph, ec)
    return r


def test_ph_electrode_t95_is_its_spec_in_conducting_solution():
    m = WaterQualityMeter(np.random.default_rng(0), MeterSpec(ph_t95_s=15.0, ph_noise_sd=0.0))
    m.immerse("cal")
    _run_meter(m, 7.0, 1000.0, 60.0)
    m.rinse()
    m.immerse("beaker")
    r = _run_meter(m, 4.0, 1000.0, 15.0)
    assert r.ph == pytest.approx(7.0 - 0.95 * 3.0, abs=0.02)


def test_ph_response_is_slower_in_low_conductivity_water():
    def at_10_s(ec):
        m = WaterQualityMeter(np.random.default_rng(0), MeterSpec(ph_noise_sd=0.0))
        m.immerse("b")
        return _run_meter(m, 5.0, ec, 10.0).ph

    assert at_10_s(5.0) > at_10_s(1000.0) + 0.1  # further from 5.0, still coming down from 7


def test_meter_settles_within_a_minute_and_reads_true_values():
    m = WaterQualityMeter(np.random.default_rng(1))
    m.immerse("b")
    r = _run_meter(m, 5.12, 105.8, 90.0)
    assert r.settled
    assert r.ph == pytest.approx(5.12, abs=0.02)
    assert r.ec_us_cm == pytest.approx(105.8, rel=0.01)


def test_meter_not_settled_right_after_immersion():
    m = WaterQualityMeter(np.random.default_rng(1))
    m.immerse("b")
    assert not _run_meter(m, 4.0, 1000.0, 3.0).settled


def test_ec_cell_responds_in_about_2_s():
    m = WaterQualityMeter(np.random.default_rng(2), MeterSpec(ec_rel_accuracy=0.0))
    m.immerse("b")
    r = _run_meter(m, 7.0, 1413.0, 2.0)
    assert r.ec_us_cm == pytest.approx(0.95 * 1413.0, rel=0.01)


def test_calibration_error_scales_around_ph_7_until_calibrated():
    m = WaterQualityMeter(np.random.default_rng(3), MeterSpec(ph_noise_sd=0.0),
                          slope_fraction=0.95, offset_ph=0.05)
    m.immerse("b")
    assert _run_meter(m, 4.0, 1000.0, 120.0).ph == pytest.approx(7 - 0.95 * 3 + 0.05, abs=0.011)
    m.calibrate()
    assert _run_meter(m, 4.0, 1000.0, 1.0).ph == pytest.approx(4.0, abs=0.011)
    assert m.slope_mv_per_ph == pytest.approx(59.16)


def test_carry_over_biases_reading_without_rinse_and_not_with_it():
    def reading_after_move(rinse):
        m = WaterQualityMeter(np.random.default_rng(4), MeterSpec(ph_noise_sd=0.0))
        m.immerse("acid")
        _run_meter(m, 3.0, 5000.0, 120.0)
        if rinse:
            m.rinse()
        m.immerse("buffer")
        return _run_meter(m, 7.0, 1000.0, 30.0).ph

    # After 30 s (six electrode time constants) the rinsed probe is within a digit or two; the
    # film of pH 3 acid (5 %, exchanging with tau 30 s) still pulls the unrinsed one down ~0.07.
    rinsed, unrinsed = reading_after_move(rinse=True), reading_after_move(rinse=False)
    assert rinsed == pytest.approx(7.0, abs=0.021)
    assert rinsed - unrinsed > 0.04


def test_meter_in_air_shows_no_ph():
    m = WaterQualityMeter(np.random.default_rng(5))
    r = m.step(0.1, 7.0, 100.0)
    assert r.ph is None and r.ec_us_cm == 0.0


def test_meter_drift_fault_moves_reading_over_time():
    m = WaterQualityMeter(np.random.default_rng(6), MeterSpec(ph_noise_sd=0.0))
    m.drift_ph_per_h = 0.6
    m.immerse("b")
    assert _run_meter(m, 7.0, 1000.0, 600.0).ph == pytest.approx(7.1, abs=0.011)


def test_t95_to_tau():
    assert t95_to_tau(3.0) * math.log(20) == pytest.approx(3.0)


# -- dispenser ---------------------------------------------------------------------------------


def test_dispenser_delivers_requested_volume_within_relative_error():
    d = Dispenser("HCl", 0.087, np.random.default_rng(0), rel_error_sd=0.01)
    outs = [d.dispense(ml=1.0).delivered_ml for _ in range(200)]
    assert np.mean(outs) == pytest.approx(1.0, abs=0.003)
    assert 0.005 < np.std(outs) < 0.015


def test_dispenser_by_mass_uses_stock_density():
    d = Dispenser("NaOH", 0.1, np.random.default_rng(1), rel_error_sd=0.0)
    out = d.dispense(g=2.0)
    assert out.delivered_g == pytest.approx(2.0)
    assert out.molar == 0.1


def test_clogged_dispenser_delivers_nothing_until_unclogged():
    d = Dispenser("HCl", 0.1, np.random.default_rng(2))
    d.clog()
    out = d.dispense(ml=2.0)
    assert out.clogged and out.delivered_ml == 0.0
    d.unclog()
    assert d.dispense(ml=2.0).delivered_ml > 1.9


def test_dispenser_rejects_out_of_range_amounts():
    d = Dispenser("HCl", 0.1, np.random.default_rng(3), max_ml=10.0)
    with pytest.raises(ValueError):
        d.dispense(ml=11.0)
    with pytest.raises(ValueError):
        d.dispense(ml=-1.0)
    with pytest.raises(ValueError):
        d.dispense()


# -- fault injection (sim.faults) --------------------------------------------------------------

from sim.faults import FaultConfig, FaultInjector, FaultKind  # noqa: E402


def test_fault_injector_is_deterministic_given_seed():
    cfg = FaultConfig(dropped_object_p=0.3, clogged_dispenser_p=0.2)
    a, b = FaultInjector(cfg, 11), FaultInjector(cfg, 11)
    fa = [a.check(FaultKind.DROPPED_OBJECT) for _ in range(100)]
    fb = [b.check(FaultKind.DROPPED_OBJECT) for _ in range(100)]
    assert fa == fb
    assert 15 < sum(f is not None for f in fa) < 45


def test_fault_kinds_have_independent_streams():
    cfg = FaultConfig(dropped_object_p=0.3, clogged_dispenser_p=0.3)
    a, b = FaultInjector(cfg, 12), FaultInjector(cfg, 12)
    for _ in range(50):
        b.check("dropped_object")
    assert [a.check("clogged_dispenser") for _ in range(50)] == [
        b.check("clogged_dispenser") for _ in range(50)
    ]


def test_no_faults_by_default():
    inj = FaultInjector(None, 0)
    assert all(inj.check(k) is None for k in FaultKind for _ in range(200))


def test_trigger_forces_a_fault_at_the_nth_opportunity():
    inj = FaultInjector(FaultConfig(triggers={"clogged_dispenser": (3,)}), 0)
    fired = [inj.check("clogged_dispenser", context="dispense HCl") for _ in range(5)]
    assert [f is not None for f in fired] == [False, False, True, False, False]
    assert fired[2].forced and fired[2].to_dict()["context"] == "dispense HCl"


def test_fault_config_rejects_bad_probability_and_unknown_trigger():
    with pytest.raises(ValueError):
        FaultConfig(missing_reading_p=1.5)
    with pytest.raises(ValueError, match="valid"):
        FaultConfig(triggers={"earthquake": (1,)})


def test_meter_settled_indicator_stays_on_for_a_steady_signal_at_the_labs_tick():
    # The lab steps its instruments every 20 ms; the window must span the whole settle window at
    # that tick, whatever the clock's floating-point rounding (it once ended one tick short).
    m = WaterQualityMeter(np.random.default_rng(3))
    m.immerse("b")
    _run_meter(m, 5.2, 217.0, 45.0, dt=0.02)
    flags = [m.step(0.02, 5.2, 217.0).settled for _ in range(500)]
    assert all(flags)
