"""Outflow of a tilted open cylinder: an analytic pour model driven by the vessel's pose.

Not particles: particles cannot resolve 0.01 g at real time on two cores. The model is the
quasi-static tilted-container picture of Noda & Terashima (2006/07) and Kabasawa & Noda (2021):

* **Retained volume.** A cylinder (radius R, wall height H) tilted by theta holds below its lip
  ``V = pi R^2 (H - R tan theta)`` while the free surface still spans the base, and the
  cylindrical wedge (ungula) volume once the base uncovers (:func:`retained_volume_m3`).
* **Head over the lip.** Liquid in excess of the retained volume stands above the lip level;
  its head is the excess divided by the free-surface area.
* **Weir over a circular lip.** The rim, seen by the outflowing liquid, is an ellipse with
  semi-axes R and R sin theta; ``Q = Cd sqrt(2 g) * integral_0^h w(z) sqrt(h - z) dz`` over the
  lip's width ``w(z)`` at height z above the lowest rim point.
* **Capillary threshold with hysteresis.** A dry lip holds a meniscus back until the head passes
  a fraction of the capillary length ``l_c = sqrt(sigma / (rho g))``; once wet, flow restarts at a
  much smaller head (the wet-lip hysteresis every pouring robot sees).
* **Viscous limit.** A viscous film over the lip carries at most ``rho g b h^3 / (3 mu)``
  (lubrication flow); the two limits act in series, which is what slows olive oil.
* **Free fall and impact.** The stream leaves the lip with the weir velocity and falls to the
  target; it lands after ``t_f`` and pushes on the pan with its momentum flux.
* **Film dribble.** After tilt-back, the film on the pouring lip drains out by Jeffreys' law:
  film volume ``~ sqrt(mu / (rho g t))``, so the dribbled mass grows like sqrt(viscosity).

Mass is conserved exactly: every gram is either still in the source (bulk or film), in flight,
in the target or spilled; :class:`PourLedger` keeps the books.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

G = 9.81

#: Gauss-Legendre nodes/weights on [0, 1] (8 points) for the weir integral.
_GL_X = (0.0198550718, 0.1016667613, 0.2372337950, 0.4082826788, 0.5917173212, 0.7627662050, 0.8983332387, 0.9801449282)
_GL_W = (0.0506142681, 0.1111905172, 0.1568533229, 0.1813418917, 0.1813418917, 0.1568533229, 0.1111905172, 0.0506142681)


@dataclass(frozen=True, kw_only=True)
class Liquid:
    """Flow-relevant properties of a liquid at lab temperature.

    Attributes:
        name: ``"water"``, ``"sucrose_50"``, ``"olive_oil"``, or a stock's name.
        density_g_ml: g/mL.
        viscosity_mpa_s: Dynamic viscosity, mPa s.
        surface_tension_mn_m: mN/m.
    """

    name: str
    density_g_ml: float
    viscosity_mpa_s: float
    surface_tension_mn_m: float

    @property
    def capillary_length_m(self) -> float:
        """``sqrt(sigma / (rho g))``, m (2.7 mm for water, 1.9 mm for olive oil)."""
        return math.sqrt(self.surface_tension_mn_m * 1e-3 / (self.density_g_ml * 1000.0 * G))


#: Below this tilt the lip no longer overhangs the target: a lip film runs back inside, rad.
DRIP_MIN_TILT_RAD = 0.2

WATER = Liquid(name="water", density_g_ml=0.997, viscosity_mpa_s=0.89, surface_tension_mn_m=72.0)


# -- geometry ----------------------------------------------------------------------------------


def _segment_area(a: float, r: float) -> float:
    """Area of the part of a disc of radius ``r`` with x > a, m^2."""
    a = min(max(a, -r), r)
    return r * r * math.acos(a / r) - a * math.sqrt(max(r * r - a * a, 0.0))


def retained_volume_m3(tilt_rad: float, height_m: float, radius_m: float) -> float:
    """Volume an open cylinder tilted by ``tilt_rad`` holds below its lowest rim point, m^3.

    Exact for a right circular cylinder: while ``tan(theta) <= H / (2R)`` the surface spans the
    base and ``V = pi R^2 (H - R tan theta)``; beyond, the liquid is a cylindrical wedge whose
    surface meets the base at ``x0 = R - H / tan(theta)``:
    ``V = (H - R t) A(x0) + t (2/3) (R^2 - x0^2)^(3/2)`` with A the disc segment beyond x0.
    At 90 degrees and beyond nothing is retained.
    """
    if tilt_rad <= 0:
        return math.pi * radius_m**2 * height_m
    if tilt_rad >= math.pi / 2:
        return 0.0
    t = math.tan(tilt_rad)
    r, h = radius_m, height_m
    if t <= h / (2 * r):
        return math.pi * r * r * (h - r * t)
    x0 = r - h / t
    return (h - r * t) * _segment_area(x0, r) + t * (2.0 / 3.0) * max(r * r - x0 * x0, 0.0) ** 1.5


def surface_area_m2(tilt_rad: float, height_m: float, radius_m: float) -> float:
    """Area of the free surface at the lip level of a cylinder tilted by ``tilt_rad``, m^2."""
    theta = min(max(tilt_rad, 0.0), math.pi / 2 - 1e-6)
    t = math.tan(theta)
    r = radius_m
    if t <= height_m / (2 * r):
        return math.pi * r * r / math.cos(theta)
    # Near and past horizontal the wedge's surface shrinks to nothing while the liquid gushes
    # out through the whole opening: the opening's area bounds the head from above.
    return max(_segment_area(r - height_m / t, r) / math.cos(theta), math.pi * r * r)


def critical_tilt_rad(fill_m3: float, height_m: float, radius_m: float) -> float:
    """Tilt at which liquid of volume ``fill_m3`` first reaches the lip, rad.

    Closed form when the vessel is at least half full (``h >= H/2``, fill height ``h``):
    ``tan(theta_c) = (H - h) / R``. Below half full it solves the wedge volume numerically.
    """
    full = math.pi * radius_m**2 * height_m
    if fill_m3 >= full:
        return 0.0
    if fill_m3 <= 0:
        return math.pi / 2
    h = fill_m3 / (math.pi * radius_m**2)
    if h >= height_m / 2:
        return math.atan2(height_m - h, radius_m)
    lo, hi = math.atan2(height_m / 2, radius_m), math.pi / 2
    for _ in range(60):  # retained volume falls monotonically with tilt
        mid = 0.5 * (lo + hi)
        if retained_volume_m3(mid, height_m, radius_m) > fill_m3:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def lip_width_m(z_m: float, tilt_rad: float, radius_m: float) -> float:
    """Width of the rim at height ``z_m`` above its lowest point (the rim is an ellipse), m."""
    sin_t = max(math.sin(min(tilt_rad, math.pi / 2)), 1e-3)
    s = min(max(z_m / (radius_m * sin_t), 0.0), 2.0)
    return 2.0 * radius_m * math.sqrt(max(1.0 - (1.0 - s) ** 2, 0.0))


# -- flow ---------------------------------------------------------------------------------------


@dataclass(kw_only=True)
class PourParams:
    """Empirical constants of the flow model (the liquid's own properties come from ``Liquid``).

    Attributes:
        discharge_coeff: Weir discharge coefficient Cd, 1 (0.6 for a sharp-crested weir).
        dry_lip_fraction: Head needed to break a dry meniscus, in capillary lengths.
        wet_lip_fraction: Head needed over a wet lip, in capillary lengths.
        film_wet_length_m: Length of the wetted pouring lip and spout region that drains
            outward after tilt-back, m.
        film_out_fraction: Share of that film that drips out over the lip (the rest runs back), 1.
        film_t0_s: Drainage age of the film at tilt-back (Jeffreys' t), s.
    """

    discharge_coeff: float = 0.6
    dry_lip_fraction: float = 0.45
    wet_lip_fraction: float = 0.08
    film_wet_length_m: float = 0.03
    film_out_fraction: float = 0.3
    film_t0_s: float = 1.0


def weir_flow_m3_s(head_m: float, tilt_rad: float, radius_m: float, liquid: Liquid, params: PourParams) -> float:
    """Volume flow over the lip at ``head_m`` above the lowest rim point, m^3/s.

    Inertial weir flow over the elliptical rim in series with the viscous film limit.
    """
    if head_m <= 0:
        return 0.0
    integral = 0.0
    for x, w in zip(_GL_X, _GL_W):
        z = x * head_m
        integral += w * lip_width_m(z, tilt_rad, radius_m) * math.sqrt(head_m - z)
    q_inertial = params.discharge_coeff * math.sqrt(2 * G) * integral * head_m
    # Lubrication flow of a film of the weir's critical depth (2/3 h) over the lip.
    width = lip_width_m(min(head_m, radius_m * math.sin(min(tilt_rad, math.pi / 2))), tilt_rad, radius_m)
    depth = 2.0 / 3.0 * head_m
    mu = liquid.viscosity_mpa_s * 1e-3
    q_viscous = liquid.density_g_ml * 1000.0 * G * width * depth**3 / (3.0 * mu)
    if q_inertial <= 0 or q_viscous <= 0:
        return 0.0
    return 1.0 / (1.0 / q_inertial + 1.0 / q_viscous)


def jeffreys_film_m3(width_m: float, length_m: float, liquid: Liquid, age_s: float) -> float:
    """Volume of a draining film on a wall ``length_m`` long after ``age_s`` of drainage, m^3.

    Jeffreys (1930): thickness ``sqrt(mu x / (rho g t))`` at distance x from the top, so the film
    holds ``(2/3) W L^1.5 sqrt(mu / (rho g t))``.
    """
    mu = liquid.viscosity_mpa_s * 1e-3
    rho = liquid.density_g_ml * 1000.0
    return (2.0 / 3.0) * width_m * length_m**1.5 * math.sqrt(mu / (rho * G * max(age_s, 1e-6)))


@dataclass(kw_only=True)
class PourLedger:
    """Where every gram of a pour is, g. ``source_g + film_g + in_flight_g + poured_g +
    spilled_g`` never changes."""

    source_g: float
    film_g: float = 0.0
    in_flight_g: float = 0.0
    poured_g: float = 0.0
    spilled_g: float = 0.0

    @property
    def total_g(self) -> float:
        """The invariant sum, g."""
        return self.source_g + self.film_g + self.in_flight_g + self.poured_g + self.spilled_g


@dataclass
class _Parcel:
    land_in_s: float
    mass_g: float
    into_target: bool
    impact_m_s: float


@dataclass(kw_only=True)
class PourModel:
    """One pour from a held cylindrical vessel, advanced with the vessel's pose each tick.

    Args:
        height_m: Inner wall height of the source, m.
        radius_m: Inner radius of the source, m.
        liquid: What is poured.
        contents_g: Liquid in the source at the start, g.
        params: Empirical flow constants.
    """

    height_m: float
    radius_m: float
    liquid: Liquid = WATER
    contents_g: float = 0.0
    params: PourParams = field(default_factory=PourParams)
    wet_lip: bool = False
    #: Effective gravity in g while the wrist taps the vessel: a meniscus that holds a drop
    #: against 1 g lets it go at a few g (capillary length ~ 1 / sqrt(g)).
    accel_g: float = 1.0

    def __post_init__(self) -> None:
        self.ledger = PourLedger(source_g=self.contents_g)
        self._parcels: list[_Parcel] = []
        self._flowing = False
        self._film_at_back_g = 0.0  # lip film when the flow last stopped, g
        self._since_back_s = 0.0
        self.impact_g = 0.0
        self.max_flow_g_s = 0.0
        self.flow_g_s = 0.0  # mean flow over the lip in the last step, g/s

    # -- quasi-static state ------------------------------------------------------------------

    def head_m(self, tilt_rad: float) -> float:
        """Height of the liquid surface above the lowest rim point, m (<= 0: below the lip)."""
        vol = self.ledger.source_g / self.liquid.density_g_ml * 1e-6
        excess = vol - retained_volume_m3(tilt_rad, self.height_m, self.radius_m)
        if excess <= 0:
            # Below the lip: a negative head, scaled like one (the exact drop is not needed).
            return excess / (math.pi * self.radius_m**2)
        return excess / surface_area_m2(tilt_rad, self.height_m, self.radius_m)

    def outflow_g_s(self, tilt_rad: float) -> float:
        """Mass flow over the lip at this tilt with the present contents, g/s (no side effects)."""
        head = self.head_m(tilt_rad)
        frac = self.params.wet_lip_fraction if self.wet_lip else self.params.dry_lip_fraction
        threshold = frac * self.liquid.capillary_length_m / math.sqrt(max(self.accel_g, 1.0))
        if head <= threshold or tilt_rad >= math.pi:
            return 0.0
        # The meniscus pinned at the lip holds back the threshold head; what stands above flows.
        q = weir_flow_m3_s(head - threshold, tilt_rad, self.radius_m, self.liquid, self.params)
        return q * 1e6 * self.liquid.density_g_ml

    def stream_speed_m_s(self, tilt_rad: float) -> float:
        """Speed with which liquid leaves the lip, m/s (weir velocity sqrt(2 g h))."""
        return math.sqrt(2 * G * max(self.head_m(tilt_rad), 0.0))

    # -- time stepping -----------------------------------------------------------------------

    def step(self, dt_s: float, tilt_rad: float, fall_m: float, into_target: bool, substeps: int = 4) -> float:
        """Advance ``dt_s`` at ``tilt_rad``; returns the mass that landed this step, g.

        Args:
            dt_s: Step, s.
            tilt_rad: Tilt of the source's axis from upright (from MuJoCo), rad.
            fall_m: Height of the lip above the surface the stream lands on, m.
            into_target: Whether the stream's landing point lies inside the target's opening.
            substeps: Outflow substeps (the head relaxes within ~0.1 s for water).

        Landed mass that hit the target is in ``ledger.poured_g``, the rest in ``spilled_g``;
        ``impact_g`` holds the stream's momentum flux on the landing surface in grams-force.
        """
        # What leaves the lip this step, g, summed in this order: drops a tap shakes loose, the
        # flow over the lip, then what the lip film drips.
        released = self._tap_drops_g(tilt_rad)
        flowing = False
        h = dt_s / substeps
        for _ in range(substeps):
            flow = self.outflow_g_s(tilt_rad)
            if flow > 0:
                flowing = True
                self.wet_lip = True
                out = min(flow * h, self.ledger.source_g)
                self.ledger.source_g -= out
                released += out
                self.max_flow_g_s = max(self.max_flow_g_s, flow)
        released += self._lip_film_g(flowing, tilt_rad, dt_s)
        self._flowing = flowing
        self.flow_g_s = (released / dt_s) if flowing else 0.0
        if released > 0:
            self._launch(released, tilt_rad, fall_m, into_target)
        return self._land(dt_s)

    def _tap_drops_g(self, tilt_rad: float) -> float:
        """While the wrist taps: what stands above the (now lower) meniscus threshold pinches off
        as drops at once instead of creeping over the lip; returns their mass, g."""
        if not (self.accel_g > 1.0 and tilt_rad < math.pi):
            return 0.0
        frac = self.params.wet_lip_fraction if self.wet_lip else self.params.dry_lip_fraction
        thr = frac * self.liquid.capillary_length_m / math.sqrt(self.accel_g)
        excess_head = self.head_m(tilt_rad) - thr
        if excess_head <= 0:
            return 0.0
        drop_g = min(excess_head * surface_area_m2(tilt_rad, self.height_m, self.radius_m) * 1e6 * self.liquid.density_g_ml, self.ledger.source_g)
        self.ledger.source_g -= drop_g
        return drop_g

    def _lip_film_g(self, flowing: bool, tilt_rad: float, dt_s: float) -> float:
        """The film on the outside of the lip: laid down while liquid runs over it, dripping off
        while the vessel still overhangs, running back in once upright. Returns the drip, g."""
        if flowing:
            # Liquid running over the lip leaves a film on it; a fresh film replaces the old one.
            target_film_g = min(self._film_mass_g(), self.ledger.source_g)
            if self.ledger.film_g < target_film_g:
                move = target_film_g - self.ledger.film_g
                self.ledger.source_g -= move
                self.ledger.film_g += move
            self._film_at_back_g = self.ledger.film_g
            self._since_back_s = 0.0
        elif self.ledger.film_g > 0 and tilt_rad > DRIP_MIN_TILT_RAD:
            # Below the flow threshold but still overhanging: the lip film drips out. Jeffreys:
            # the film left after t is ~ sqrt(t0 / (t0 + t)) of what it was at tilt-back.
            t0 = self.params.film_t0_s
            f_before = 1.0 - math.sqrt(t0 / (t0 + self._since_back_s))
            self._since_back_s += dt_s
            f_now = 1.0 - math.sqrt(t0 / (t0 + self._since_back_s))
            drip = min((f_now - f_before) * self._film_at_back_g, self.ledger.film_g)
            self.ledger.film_g -= drip
            return drip
        elif self.ledger.film_g > 0:
            # Upright again: what is left of the film runs back into the vessel.
            self.ledger.source_g += self.ledger.film_g
            self.ledger.film_g = 0.0
        return 0.0

    def _launch(self, released_g: float, tilt_rad: float, fall_m: float, into_target: bool) -> None:
        """Put what left the lip in flight as one parcel, landing after its fall."""
        v0 = self.stream_speed_m_s(tilt_rad)
        # The stream leaves the lip roughly horizontally, so it falls from rest vertically.
        t_fall = math.sqrt(2 * max(fall_m, 0.0) / G)
        v_impact = math.sqrt(v0 * v0 + 2 * G * max(fall_m, 0.0))
        self._parcels.append(_Parcel(t_fall, released_g, into_target, v_impact))
        self.ledger.in_flight_g += released_g

    def _land(self, dt_s: float) -> float:
        """Land the parcels whose fall ended this step: into the target or spilled. Sets
        ``impact_g``; returns the mass that landed in the target, g."""
        landed = 0.0
        impact_n = 0.0
        for p in self._parcels:
            p.land_in_s -= dt_s
        while self._parcels and self._parcels[0].land_in_s <= 0:
            p = self._parcels.pop(0)
            self.ledger.in_flight_g -= p.mass_g
            if p.into_target:
                self.ledger.poured_g += p.mass_g
                landed += p.mass_g
                impact_n += p.mass_g / 1000.0 / dt_s * p.impact_m_s
            else:
                self.ledger.spilled_g += p.mass_g
        self.impact_g = impact_n / G * 1000.0
        return landed

    def _film_mass_g(self) -> float:
        """Mass of the outer lip film that will drip out after tilt-back, g (~ sqrt(mu))."""
        p = self.params
        vol = jeffreys_film_m3(1.2 * self.radius_m, p.film_wet_length_m, self.liquid, p.film_t0_s)
        return vol * p.film_out_fraction * 1e6 * self.liquid.density_g_ml

    @property
    def in_flight(self) -> bool:
        """Liquid is still falling."""
        return bool(self._parcels)

    @property
    def flowing(self) -> bool:
        """Liquid ran over the lip in the last step."""
        return self._flowing

    @staticmethod
    def free_fall_s(drop_m: float) -> float:
        """Time for the stream to fall ``drop_m`` from rest, s."""
        return math.sqrt(max(drop_m, 0.0) * 2 / G)
