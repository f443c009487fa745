"""Chemistry pinned against the published reference data (shared/reference/README.md)."""

import math

import pytest

from sim.chemistry import ChemistryError, Solution
from sim.reagents import water_density_g_ml

# NIST primary KCl standards, molality basis, uS/cm (Wu, Koch & Pratt 1991).
KCL_25C = {0.01: 1408.23, 0.1: 12824.6}
KCL_20C = {0.01: 1273.03, 0.1: 11615.9}


@pytest.mark.parametrize("molality", sorted(KCL_25C))
def test_kcl_standard_conductivity_at_25c_within_1_percent(molality):
    s = Solution.from_molalities({"KCl": molality})
    assert s.ec_us_cm == pytest.approx(KCL_25C[molality], rel=0.01)


@pytest.mark.parametrize("molality", sorted(KCL_20C))
def test_kcl_raw_conductivity_at_20c_matches_uncompensated_standard(molality):
    s = Solution.from_molalities({"KCl": molality}, temp_c=20.0)
    assert s.equilibrium.ec_raw_us_cm == pytest.approx(KCL_20C[molality], rel=0.01)


def test_ec_is_compensated_to_25c_like_a_meter():
    # A meter reading a 20 C standard shows (nearly) its 25 C value.
    s = Solution.from_molalities({"KCl": 0.01}, temp_c=20.0)
    assert s.ec_us_cm == pytest.approx(KCL_25C[0.01], rel=0.01)
    assert s.ec_us_cm > s.equilibrium.ec_raw_us_cm


@pytest.mark.parametrize(
    ("molalities", "ph"),
    [
        ({"KHP": 0.05}, 4.005),
        ({"KH2PO4": 0.025, "Na2HPO4": 0.025}, 6.865),
        ({"KH2PO4": 0.008695, "Na2HPO4": 0.03043}, 7.413),
    ],
    ids=["phthalate", "phosphate_1_1", "phosphate_1_3.5"],
)
def test_primary_ph_buffers_within_0_02(molalities, ph):
    assert Solution.from_molalities(molalities).ph == pytest.approx(ph, abs=0.02)


def test_1mm_kh2po4_sample_ph_and_ec():
    # Reference: "pH 5.12, about 106 uS/cm". PHREEQC gives 5.117 and 105.8 uS/cm.
    s = Solution(water_ml=50.0, solutes={"KH2PO4": 50.0 * water_density_g_ml(25) * 1e-6})
    assert s.ph == pytest.approx(5.12, abs=0.02)
    assert s.ec_us_cm == pytest.approx(106.0, rel=0.02)


def test_air_equilibrated_water_ph_about_5_6():
    assert Solution(co2_exchange=True).ph == pytest.approx(5.6, abs=0.05)


def test_co2_exchange_dissolves_carbon_and_closed_water_is_neutral():
    assert Solution(co2_exchange=True).totals["C"] > 0
    closed = Solution()
    assert "C" not in closed.totals
    assert closed.ph == pytest.approx(7.0, abs=0.01)


def test_acetic_acid_0_1_molal_ph_from_pka_4_756():
    # Weak-acid estimate: pH ~ (pKa - log c)/2 = 2.88 before activity corrections.
    assert Solution.from_molalities({"acetic_acid": 0.1}).ph == pytest.approx(2.88, abs=0.03)


def test_equimolar_acetate_buffer_sits_near_pka():
    s = Solution.from_molalities({"acetic_acid": 0.01, "sodium_acetate": 0.01})
    assert s.ph == pytest.approx(4.756, abs=0.1)


def test_dilution_with_water_changes_concentration_not_moles():
    s = Solution(water_ml=50.0, solutes={"KCl": 1e-3})
    before_ec, before_totals = s.ec_us_cm, dict(s.totals)
    s.add("water", ml=50.0)
    assert dict(s.totals) == before_totals
    assert s.molality("K") == pytest.approx(1e-3 / (100 * water_density_g_ml(25) / 1000), rel=1e-9)
    assert s.ec_us_cm < 0.55 * before_ec


def test_stock_addition_brings_its_water():
    s = Solution(water_ml=50.0)
    w0 = s.water_g
    s.add("HCl", molar=0.1, ml=10.0)
    assert s.totals["Cl"] == pytest.approx(1e-3)
    assert s.water_g - w0 == pytest.approx(10.0 * 0.997, rel=0.005)
    assert s.volume_ml == pytest.approx(60.0, rel=0.01)


def test_stock_by_mass_equals_stock_by_volume():
    a, b = Solution(), Solution()
    grams = a.add("NaOH", molar=0.1, ml=5.0)
    b.add("NaOH", molar=0.1, g=grams)
    assert b.totals["Na"] == pytest.approx(a.totals["Na"], rel=1e-12)
    assert b.mass_g == pytest.approx(a.mass_g, rel=1e-12)


def test_solid_addition_by_mass_adds_moles_and_mass():
    s = Solution(water_ml=50.0)
    m0 = s.mass_g
    s.add("KCl", g=0.05)
    assert s.totals["K"] == pytest.approx(0.05 / 74.551)
    assert s.mass_g - m0 == pytest.approx(0.05)


def test_strong_acid_lowers_buffered_sample_ph_by_a_bounded_amount():
    s = Solution(water_ml=50.0, solutes={"KH2PO4": 5e-5, "Na2HPO4": 5e-5})
    ph0 = s.ph
    s.add("HCl", molar=0.1, ml=0.1)  # 10 umol H+ into 100 umol of buffer
    assert s.ph < ph0 - 0.05
    assert s.ph > ph0 - 0.5  # the buffer holds: unbuffered water would drop by > 2 pH


def test_strong_base_raises_ph():
    s = Solution(water_ml=50.0, solutes={"KH2PO4": 5e-5})
    ph0 = s.ph
    s.add("NaOH", molar=0.1, ml=0.2)
    assert s.ph > ph0 + 0.1


def test_adding_kcl_raises_ec_and_shifts_ph_through_ionic_strength():
    s = Solution(water_ml=50.0, solutes={"KH2PO4": 5e-5})
    ph0, ec0 = s.ph, s.ec_us_cm
    s.add("KCl", g=0.05)
    assert s.ec_us_cm > 5 * ec0
    assert 0.005 < ph0 - s.ph < 0.2


def test_temperature_change_invalidates_cached_result():
    s = Solution.from_molalities({"KCl": 0.01})
    raw25 = s.equilibrium.ec_raw_us_cm
    s.temp_c = 30.0
    assert s.equilibrium.ec_raw_us_cm > raw25 * 1.05


def test_copy_is_independent():
    s = Solution(solutes={"KCl": 1e-4})
    c = s.copy()
    c.add("HCl", molar=0.1, ml=1.0)
    assert "Cl" in s.totals and s.totals["Cl"] == pytest.approx(1e-4)
    assert c.ph < s.ph


def test_blend_endpoints_reproduce_each_solution():
    a = Solution(solutes={"KH2PO4": 5e-5})
    b = a.copy()
    b.add("HCl", molar=0.1, ml=0.5)
    assert a.blend(b, 0.0).ph == pytest.approx(a.ph, abs=1e-9)
    assert a.blend(b, 1.0).ph == pytest.approx(b.ph, abs=1e-9)
    assert b.ph < a.blend(b, 0.5).ph < a.ph


def test_cached_reads_are_fast():
    import time

    s = Solution(solutes={"KH2PO4": 5e-5})
    s.ph
    t0 = time.perf_counter()
    for _ in range(10_000):
        s.ph
    assert time.perf_counter() - t0 < 0.05


def test_unknown_reagent_error_lists_valid_names():
    with pytest.raises(ChemistryError) as exc:
        Solution().add("H2SO4", molar=0.1, ml=1.0)
    assert "H2SO4" in str(exc.value) and "HCl" in str(exc.value) and "KH2PO4" in str(exc.value)


@pytest.mark.parametrize(
    "kwargs",
    [dict(molar=0.1), dict(molar=0.1, ml=1.0, g=1.0), dict(ml=1.0), dict(molar=0.1, ml=-1.0),
     dict(g=math.nan)],
    ids=["no_amount", "two_amounts", "volume_without_molar", "negative", "nan"],
)
def test_bad_amounts_raise_chemistry_error(kwargs):
    with pytest.raises(ChemistryError):
        Solution().add("HCl", **kwargs)


def test_reagent_aliases_are_accepted():
    s = Solution()
    s.add("acetic acid", molar=0.1, ml=1.0)
    s.add("CH3COOH", molar=0.1, ml=1.0)
    assert s.totals["Acetate"] == pytest.approx(2e-4)


@pytest.mark.parametrize(("microlitres", "ph"), [(0.32, 6.2), (0.83, 5.8)])
def test_unbuffered_nacl_window_is_half_a_microlitre_of_0_1_m_hcl(microlitres, ph):
    # Reference: in 50 mL of CO2-free 2 mM NaCl, pH 6.2 -> 5.8 takes 0.32 to 0.83 uL of 0.1 M HCl.
    s = Solution(water_ml=50.0, solutes={"NaCl": 1e-4})
    s.add("HCl", molar=0.1, ml=microlitres / 1000.0)
    assert s.ph == pytest.approx(ph, abs=0.03)
