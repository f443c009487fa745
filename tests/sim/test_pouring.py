"""The analytic pour model: tilted-cylinder geometry, weir flow, hysteresis, film, mass books."""

import math

import numpy as np
import pytest

from sim.pouring import (
    WATER,
    Liquid,
    PourModel,
    critical_tilt_rad,
    jeffreys_film_m3,
    retained_volume_m3,
)

OIL = Liquid(name="olive_oil", density_g_ml=0.914, viscosity_mpa_s=80.0, surface_tension_mn_m=32.0)
SUCROSE = Liquid(name="sucrose_50", density_g_ml=1.23, viscosity_mpa_s=15.0, surface_tension_mn_m=76.0)
H, R = 0.095, 0.0325  # 250 mL beaker


@pytest.mark.parametrize("fill_frac", [0.5, 0.6, 0.75, 0.9, 0.99])
def test_critical_tilt_matches_closed_form_tan_theta_equals_head_over_radius(fill_frac):
    h = fill_frac * H
    vol = math.pi * R**2 * h
    assert critical_tilt_rad(vol, H, R) == pytest.approx(math.atan((H - h) / R), abs=1e-12)


def test_liquid_at_the_critical_tilt_exactly_fills_the_cylinder_below_the_lip():
    for fill_frac in (0.2, 0.35, 0.5, 0.8):
        vol = math.pi * R**2 * H * fill_frac
        theta = critical_tilt_rad(vol, H, R)
        assert retained_volume_m3(theta, H, R) == pytest.approx(vol, rel=1e-9)


def test_wedge_volume_matches_numerical_integration():
    # Past tan(theta) = H / 2R the base uncovers; integrate the liquid height over the base.
    theta = 1.2
    t = math.tan(theta)
    x = np.linspace(-R, R, 4001)
    y = np.linspace(-R, R, 4001)
    X, Y = np.meshgrid(x, y)
    inside = X**2 + Y**2 <= R**2
    height = np.clip(H - (R - X) * t, 0.0, H)
    numeric = float((height * inside).sum() * (x[1] - x[0]) * (y[1] - y[0]))
    assert retained_volume_m3(theta, H, R) == pytest.approx(numeric, rel=2e-3)


def test_retained_volume_is_continuous_at_the_regime_boundary_and_zero_at_90_degrees():
    edge = math.atan(H / (2 * R))
    assert retained_volume_m3(edge - 1e-9, H, R) == pytest.approx(retained_volume_m3(edge + 1e-9, H, R), rel=1e-6)
    assert retained_volume_m3(math.pi / 2, H, R) == 0.0


def _ramp(model: PourModel, seconds: float, rate: float, top: float, into=True) -> None:
    theta, t = 0.0, 0.0
    while t < seconds:
        theta = min(theta + rate * 0.02, top)
        model.step(0.02, theta, 0.08, into)
        t += 0.02


def test_no_flow_below_the_critical_tilt():
    m = PourModel(height_m=H, radius_m=R, liquid=WATER, contents_g=150.0)
    theta_c = critical_tilt_rad(150.0 / WATER.density_g_ml * 1e-6, H, R)
    assert m.outflow_g_s(theta_c - 0.01) == 0.0
    assert m.outflow_g_s(theta_c + 0.15) > 1.0


def test_a_wet_lip_starts_flowing_at_a_smaller_tilt_than_a_dry_one():
    dry = PourModel(height_m=H, radius_m=R, contents_g=150.0)
    wet = PourModel(height_m=H, radius_m=R, contents_g=150.0, wet_lip=True)
    theta_c = critical_tilt_rad(150.0 / WATER.density_g_ml * 1e-6, H, R)
    onset = {}
    for name, m in (("dry", dry), ("wet", wet)):
        onset[name] = next(th for th in np.arange(theta_c, theta_c + 0.3, 0.002) if m.outflow_g_s(th) > 0)
    assert onset["wet"] < onset["dry"] - 0.005


def test_olive_oil_flows_slower_than_water_at_small_heads():
    theta_c = critical_tilt_rad(150e-6, H, R)
    water = PourModel(height_m=H, radius_m=R, liquid=WATER, contents_g=150 * WATER.density_g_ml, wet_lip=True)
    oil = PourModel(height_m=H, radius_m=R, liquid=OIL, contents_g=150 * OIL.density_g_ml, wet_lip=True)
    ratio = (oil.outflow_g_s(theta_c + 0.03) / OIL.density_g_ml) / (water.outflow_g_s(theta_c + 0.03) / WATER.density_g_ml)
    assert ratio < 0.5


def test_film_left_to_dribble_grows_like_the_square_root_of_viscosity():
    v_water = jeffreys_film_m3(0.04, 0.03, WATER, 1.0)
    v_oil = jeffreys_film_m3(0.04, 0.03, OIL, 1.0)
    expected = math.sqrt((OIL.viscosity_mpa_s / OIL.density_g_ml) / (WATER.viscosity_mpa_s / WATER.density_g_ml))
    assert v_oil / v_water == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("liquid", [WATER, SUCROSE, OIL], ids=lambda q: q.name)
def test_every_gram_is_in_the_source_film_air_target_or_spill(liquid):
    m = PourModel(height_m=H, radius_m=R, liquid=liquid, contents_g=120.0)
    rng = np.random.default_rng(3)
    theta = 0.0
    for i in range(1500):
        theta = float(np.clip(theta + rng.normal(0.01, 0.03), 0.0, 2.0))
        m.step(0.02, theta, 0.08, into_target=bool(i % 7))
        assert m.ledger.total_g == pytest.approx(120.0, abs=1e-9)
    assert m.ledger.poured_g > 0 and m.ledger.spilled_g > 0


def test_lip_film_drips_into_the_target_after_tilt_back_and_more_for_oil():
    dribbles = {}
    for liquid in (WATER, OIL):
        m = PourModel(height_m=H, radius_m=R, liquid=liquid, contents_g=120.0)
        _ramp(m, 3.0, 0.6, 1.3)
        while m.flowing:  # tilt back below the threshold and hold
            m.step(0.02, 0.9, 0.08, True)
        film = m.ledger.film_g
        for _ in range(100):
            m.step(0.02, 0.9, 0.08, True)
        dribbles[liquid.name] = film - m.ledger.film_g  # what left the lip as drops
    assert dribbles["water"] > 0
    assert dribbles["olive_oil"] > 3 * dribbles["water"]


def test_stream_lands_after_the_free_fall_delay():
    m = PourModel(height_m=H, radius_m=R, contents_g=150.0, wet_lip=True)
    theta = critical_tilt_rad(150e-6 / 0.997, H, R) + 0.2
    landed = [m.step(0.01, theta, 0.20, True) for _ in range(30)]
    first = next(i for i, g in enumerate(landed) if g > 0)
    assert first * 0.01 == pytest.approx(math.sqrt(2 * 0.20 / 9.81), abs=0.015)
    assert m.impact_g > 0
