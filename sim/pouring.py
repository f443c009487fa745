"""Outflow of a tilted open cylinder: how much liquid leaves per second at a given tilt.

Analytic, not particles: particles cannot reach 0.01 g at real time on two cores. The liquid
below the lip follows from the container geometry; flow starts past the critical tilt at which
the free surface reaches the lip, grows like a weir (head^1.5) beyond it and is capped by a
viscous limit. The free-fall from lip to target delays arrival at the balance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.81


@dataclass(frozen=True, kw_only=True)
class Liquid:
    """Flow-relevant properties of a liquid (20-25 C)."""

    name: str
    density_g_ml: float
    viscosity_mpa_s: float
    surface_tension_mn_m: float


WATER = Liquid(name="water", density_g_ml=0.997, viscosity_mpa_s=0.89, surface_tension_mn_m=72.0)


def critical_tilt_rad(fill_height_m: float, height_m: float, radius_m: float) -> float:
    """Tilt from upright at which the free surface of a cylinder's liquid reaches the lip.

    Closed form while the surface still spans the full base (before the bottom uncovers):
    tan(theta_c) = (H - h) / R, with fill height h, wall height H and radius R.
    """
    if fill_height_m >= height_m:
        return 0.0
    head = height_m - fill_height_m
    if head <= radius_m * math.tan(math.pi / 2 - 1e-9):
        return math.atan2(head, radius_m)
    return math.pi / 2


def retained_volume_m3(tilt_rad: float, height_m: float, radius_m: float) -> float:
    """Volume a cylinder tilted by ``tilt_rad`` holds below its lip, m^3.

    While the surface spans the base (tan(theta) <= H / (2R)), the retained liquid is the
    cylinder of height H - R tan(theta). Past that, the bottom uncovers; the wedge that is left is
    approximated by the limiting wedge volume scaled to zero at 90 degrees.
    """
    area = math.pi * radius_m**2
    t = math.tan(min(max(tilt_rad, 0.0), math.pi / 2 - 1e-6))
    if t <= height_m / (2 * radius_m):
        return area * (height_m - radius_m * t)
    # Wedge regime: V = (2/3) R^2 * (H / tan... ) -> use the cylindrical wedge formula.
    wedge_h = 2 * radius_m * t  # would-be surface drop across the diameter
    v_at_transition = area * height_m / 2
    return v_at_transition * (height_m / wedge_h) ** 2


@dataclass
class PourModel:
    """State of one pour from a held vessel.

    Args:
        height_m, radius_m: Container geometry.
        liquid: Flow properties.
        weir_coeff: Discharge coefficient of the lip (per lab: profile), 1.
    """

    height_m: float
    radius_m: float
    liquid: Liquid = WATER
    weir_coeff: float = 0.6
    wet_lip: bool = False

    def outflow_g_s(self, tilt_rad: float, contents_g: float) -> float:
        """Mass flow over the lip at this tilt, g/s."""
        if contents_g <= 0:
            return 0.0
        vol_m3 = contents_g / self.liquid.density_g_ml * 1e-6
        excess = vol_m3 - retained_volume_m3(tilt_rad, self.height_m, self.radius_m)
        # Capillary threshold: a dry lip holds back a meniscus until the head exceeds it.
        cap_head_m = (0.0005 if self.wet_lip else 0.0015) * (self.liquid.surface_tension_mn_m / 72.0)
        lip_len = self.radius_m * 1.2
        head = excess / (math.pi * self.radius_m**2) if excess > 0 else 0.0
        if head <= cap_head_m:
            return 0.0
        self.wet_lip = True
        h = head - cap_head_m * 0.5
        q_weir = self.weir_coeff * (2.0 / 3.0) * lip_len * math.sqrt(2 * G) * h**1.5  # m^3/s
        # Viscous limit: thick liquids cannot thin out over the lip as fast as a weir allows.
        q_visc = 2e-6 * (0.89 / self.liquid.viscosity_mpa_s) ** 0.5 * (h / 0.005)
        q = min(q_weir, max(q_visc, 1e-9))
        return q * 1e6 * self.liquid.density_g_ml

    def free_fall_s(self, drop_m: float) -> float:
        """Time for the stream to fall ``drop_m`` onto the target, s."""
        return math.sqrt(max(drop_m, 0.0) * 2 / G)
