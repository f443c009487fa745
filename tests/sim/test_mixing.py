"""The mixing model: an unstirred reading is wrong and drifts; stirring fixes it in seconds."""

import pytest

from sim.chemistry import Solution
from sim.mixing import MixingParams, MixingState


def _dosed_buffer():
    s = Solution(water_ml=50.0, solutes={"KH2PO4": 5e-5, "Na2HPO4": 5e-5})
    before = s.copy()
    s.add("HCl", molar=0.1, ml=0.3)
    return before, s


def test_probe_reads_pre_addition_value_right_after_a_dose():
    before, after = _dosed_buffer()
    m = MixingState()
    m.add(before)
    assert m.local_ph(after) == pytest.approx(before.ph, abs=1e-6)


def test_stirring_reaches_true_ph_within_five_time_constants():
    before, after = _dosed_buffer()
    m = MixingState(MixingParams(stirred_tau_s=3.0))
    m.add(before)
    for _ in range(150):
        m.advance(0.1, stirring=True)
    assert m.is_mixed
    assert m.local_ph(after) == pytest.approx(after.ph, abs=0.01)


def test_unstirred_reading_after_15_s_is_still_wrong_and_between_the_two():
    before, after = _dosed_buffer()
    m = MixingState(MixingParams(stirred_tau_s=3.0, unstirred_tau_s=300.0))
    m.add(before)
    m.advance(15.0, stirring=False)
    local = m.local_ph(after)
    assert after.ph < local < before.ph
    assert local - after.ph > 0.5 * (before.ph - after.ph)
    assert not m.is_mixed


def test_unstirred_reading_drifts_monotonically_toward_true_value():
    before, after = _dosed_buffer()
    m = MixingState()
    m.add(before)
    readings = []
    for _ in range(10):
        m.advance(150.0, stirring=False)  # 25 min in all: 5 unstirred time constants
        readings.append(m.local_ph(after))
    assert all(b < a for a, b in zip(readings, readings[1:]))
    assert abs(readings[-1] - after.ph) < 0.05 * (before.ph - after.ph)


def test_homogeneity_follows_first_order_law():
    m = MixingState(MixingParams(stirred_tau_s=2.0))
    m.add(Solution())
    assert m.advance(2.0, stirring=True) == pytest.approx(1 - 0.36788, abs=1e-4)


def test_time_to_mix_matches_advance():
    m = MixingState(MixingParams(stirred_tau_s=2.0, mixed_homogeneity=0.99))
    m.add(Solution())
    t = m.time_to_mix_s(stirring=True)
    assert t == pytest.approx(2.0 * 4.60517, rel=1e-4)
    m.advance(t * 1.0001, stirring=True)
    assert m.is_mixed


def test_second_dose_before_mixing_references_the_partial_blend():
    before, after = _dosed_buffer()
    m = MixingState()
    m.add(before)
    m.advance(3.0, stirring=True)  # h ~ 0.63
    probe = m.local_ph(after)
    after2 = after.copy()
    after2.add("HCl", molar=0.1, ml=0.1)
    m.add(after)
    assert m.local_ph(after2) == pytest.approx(probe, abs=0.002)


def test_fresh_state_is_mixed_and_reads_the_solution():
    s = Solution(solutes={"KCl": 1e-4})
    m = MixingState()
    assert m.is_mixed
    assert m.local_ec_us_cm(s) == s.ec_us_cm


def test_invalid_parameters_rejected():
    with pytest.raises(ValueError):
        MixingParams(stirred_tau_s=0.0)
    with pytest.raises(ValueError):
        MixingState().advance(-1.0, stirring=True)
