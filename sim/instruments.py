"""Numeric models of the pH/EC meter and the reagent dispensers (the balance: ``sim.balance``).

The physics supplies the truth each step: the composition at the probe tip, the dose a tube is
asked for. These models turn truth into what the instrument displays or delivers: lag, noise,
quantisation, stability flags, calibration error, carry-over and faults. All randomness comes
from a ``numpy.random.Generator`` passed in, so a seeded run is reproducible.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim.lag import lowpass, t95_to_tau
from sim.reagents import get_reagent, stock_density_g_ml

#: Nernst slope at 25 C, mV per pH unit.
NERNST_MV_PER_PH = 59.16


# -- pH / EC meter -----------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class MeterSpec:
    """A combined pH electrode and conductivity cell.

    Attributes:
        ph_t95_s: pH t95 in well-conducting solution (>= ``low_ec_threshold_us_cm``), s.
        ph_t95_max_s: pH t95 limit in very dilute solutions, s.
        low_ec_threshold_us_cm: Below this conductivity the pH response slows, uS/cm.
        ec_t95_s: Conductivity t95, s.
        ph_resolution: Display digit, pH.
        ph_noise_sd: Electrode noise, pH (sd).
        ec_rel_accuracy: +/- relative error band of the EC reading (noise sd is half), 1.
        carryover_fraction: Share of the previous solution the probe reports right after moving
            without a rinse (film in the junction and on the cell), 1.
        carryover_tau_s: Time constant with which that film exchanges, s.
        settle_window_s: The reading counts as settled when its drift over this window is below
            one pH digit and 0.5 % EC, s.
    """

    ph_t95_s: float = 15.0
    ph_t95_max_s: float = 30.0
    low_ec_threshold_us_cm: float = 100.0
    ec_t95_s: float = 2.0
    ph_resolution: float = 0.01
    ph_noise_sd: float = 0.003
    ec_rel_accuracy: float = 0.005
    carryover_fraction: float = 0.05
    carryover_tau_s: float = 30.0
    settle_window_s: float = 5.0


@dataclass(frozen=True)
class MeterReading:
    """What the meter displays.

    Attributes:
        ph: Displayed pH (``None`` with the probe out of liquid).
        ec_us_cm: Displayed conductivity compensated to 25 C, uS/cm (0 in air).
        settled: The meter's stability indicator.
    """

    ph: float | None
    ec_us_cm: float
    settled: bool


def _ec_digit(ec_us_cm: float) -> float:
    """Auto-ranging display digit of a conductivity meter, uS/cm."""
    for limit, digit in ((20.0, 0.01), (200.0, 0.1), (2000.0, 1.0), (20000.0, 10.0)):
        if ec_us_cm < limit:
            return digit
    return 100.0


class WaterQualityMeter:
    """pH + EC probe fed the true values at its tip every step.

    Calibration error: the meter converts electrode mV to pH with a stored calibration; the
    electrode's real slope is ``slope_fraction`` of the 59.16 mV/pH the meter assumes and its
    zero point is off by ``offset_ph``. So it displays ``7 + slope_fraction * (pH - 7) +
    offset_ph`` until :meth:`calibrate` is run. ``drift_ph_per_h`` (a fault) adds to the offset
    over time.

    Args:
        rng: Noise source.
        spec: Instrument constants.
        slope_fraction: Electrode slope / Nernst slope (0.95 to 1.02 for a working electrode).
        offset_ph: Zero-point error, pH.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        spec: MeterSpec | None = None,
        slope_fraction: float = 1.0,
        offset_ph: float = 0.0,
    ) -> None:
        self.spec = spec or MeterSpec()
        self._rng = rng
        self.slope_fraction = slope_fraction
        self.offset_ph = offset_ph
        self.drift_ph_per_h = 0.0
        self._ph = 7.0  # electrode state (before calibration error), pH
        self._ec = 0.0  # cell state, uS/cm
        self._vessel: str | None = None
        self._carry_ph: float | None = None
        self._carry_ec = 0.0
        self._carry_w = 0.0
        self._clean = True
        self._immersed = False
        self._window: deque[tuple[float, float, float]] = deque()
        self._t = 0.0
        self._ec_tau_s = t95_to_tau(self.spec.ec_t95_s)
        self._ph_tau_for: tuple[float, float] | None = None  # (EC it was computed for, tau)
        self._reading = _IN_AIR

    @property
    def slope_mv_per_ph(self) -> float:
        """Electrode slope, mV/pH."""
        return self.slope_fraction * NERNST_MV_PER_PH

    @property
    def clean(self) -> bool:
        """True after a rinse, until the probe has been in a solution."""
        return self._clean

    @property
    def vessel(self) -> str | None:
        """Id of the vessel the probe is in (``None`` in air)."""
        return self._vessel if self._immersed else None

    def rinse(self) -> None:
        """Rinse the probe with water: removes carry-over."""
        self._carry_w = 0.0
        self._carry_ph = None
        self._clean = True

    def calibrate(self) -> None:
        """Two-point calibration with exact buffers: slope and offset errors vanish."""
        self.slope_fraction = 1.0
        self.offset_ph = 0.0

    def withdraw(self) -> None:
        """Lift the probe out of the liquid (its film of the last solution stays on it)."""
        self._immersed = False

    def immerse(self, vessel_id: str) -> None:
        """Put the probe into ``vessel_id``; without a rinse in between, the last solution's
        film (``carryover_fraction``) contaminates what the probe reports at first."""
        if self._vessel is not None and vessel_id != self._vessel and not self._clean:
            self._carry_ph, self._carry_ec = self._ph, self._ec
            self._carry_w = self.spec.carryover_fraction
        self._vessel = vessel_id
        self._immersed = True
        self._clean = False
        self._window.clear()

    def _ph_tau_s(self, ec_us_cm: float) -> float:
        memo = self._ph_tau_for
        if memo is not None and memo[0] == ec_us_cm:
            return memo[1]
        tau = self._ph_tau_uncached(ec_us_cm)
        self._ph_tau_for = (ec_us_cm, tau)
        return tau

    def _ph_tau_uncached(self, ec_us_cm: float) -> float:
        s = self.spec
        slow = (s.low_ec_threshold_us_cm / max(ec_us_cm, 1e-3)) ** 0.25
        return t95_to_tau(min(s.ph_t95_max_s, s.ph_t95_s * max(1.0, slow)))

    def step(self, dt_s: float, ph: float | None, ec_us_cm: float | None) -> MeterReading:
        """Advance by ``dt_s`` with the true ``ph`` and ``ec_us_cm`` at the tip (``None`` in air)."""
        self._t += dt_s
        self.offset_ph += self.drift_ph_per_h * dt_s / 3600.0
        if not self._immersed or ph is None or ec_us_cm is None:
            self._ec = lowpass(self._ec, 0.0, dt_s, self._ec_tau_s)
            if self._window:
                self._window.clear()
            self._reading = _IN_AIR
            return self._reading
        w = self._carry_w
        target_ph = ph if self._carry_ph is None else (1 - w) * ph + w * self._carry_ph
        target_ec = (1 - w) * ec_us_cm + w * self._carry_ec
        self._carry_w = w * math.exp(-dt_s / self.spec.carryover_tau_s)
        self._ph = lowpass(self._ph, target_ph, dt_s, self._ph_tau_s(ec_us_cm))
        self._ec = lowpass(self._ec, target_ec, dt_s, self._ec_tau_s)

        shown_ph = 7.0 + self.slope_fraction * (self._ph - 7.0) + self.offset_ph
        shown_ph += self._rng.normal(0.0, self.spec.ph_noise_sd)
        res = self.spec.ph_resolution
        shown_ph = round(round(shown_ph / res) * res, 4)
        shown_ec = max(0.0, self._ec * (1 + self._rng.normal(0.0, self.spec.ec_rel_accuracy / 2)))
        digit = _ec_digit(shown_ec)
        shown_ec = round(round(shown_ec / digit) * digit, 4)

        # The stability indicator looks at the noise-free signal's drift over a window, as a
        # meter's averaging filter does; a noisy instantaneous digit would never settle.
        self._window.append((self._t, self._ph, self._ec))
        # Keep the newest sample that is at least a window old, so the window spans the whole
        # settle window: dropping every sample older than it left a span one tick short, and
        # whether the indicator ever came on depended on the clock's rounding.
        while len(self._window) > 1 and self._t - self._window[1][0] >= self.spec.settle_window_s - 1e-9:
            self._window.popleft()
        t0, ph0, ec0 = self._window[0]
        settled = (
            self._t - t0 >= self.spec.settle_window_s - 1e-9
            and abs(self._ph - ph0) < res
            and abs(self._ec - ec0) <= self.spec.ec_rel_accuracy * max(self._ec, 1.0)
        )
        self._reading = MeterReading(shown_ph, shown_ec, settled)
        return self._reading

    @property
    def reading(self) -> MeterReading:
        """The latest reading."""
        return self._reading


#: What the meter shows with the probe out of liquid.
_IN_AIR = MeterReading(None, 0.0, False)


# -- dispenser ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Dispense:
    """The result of one dispense.

    Attributes:
        reagent: Canonical reagent name.
        requested_ml: Volume asked for, mL.
        delivered_ml: Volume that came out, mL.
        delivered_g: Its mass, g.
        molar: True concentration of the stock, mol/L.
        clogged: The dispenser was clogged (nothing came out).
    """

    reagent: str
    requested_ml: float
    delivered_ml: float
    delivered_g: float
    molar: float
    clogged: bool


class Dispenser:
    """A bottle-top dispenser for one stock.

    Args:
        reagent: Reagent name (see :mod:`sim.reagents`).
        molar: True concentration of the stock, mol/L (from the lab profile, not the label).
        rng: Noise source.
        rel_error_sd: Random relative volume error (sd), 1.
        bias: Systematic relative volume error of this dispenser, 1.
        max_ml: Largest single dispense, mL.
    """

    def __init__(
        self,
        reagent: str,
        molar: float,
        rng: np.random.Generator,
        rel_error_sd: float = 0.01,
        bias: float = 0.0,
        max_ml: float = 25.0,
    ) -> None:
        self.reagent = get_reagent(reagent)
        self.molar = molar
        self.rel_error_sd = rel_error_sd
        self.bias = bias
        self.max_ml = max_ml
        self._rng = rng
        self.clogged = False

    def clog(self) -> None:
        """Fault: the nozzle is blocked; dispenses deliver nothing until :meth:`unclog`."""
        self.clogged = True

    def unclog(self) -> None:
        """Clear the blockage."""
        self.clogged = False

    def density_g_ml(self, temp_c: float = 25.0) -> float:
        """Density of the stock, g/mL."""
        return stock_density_g_ml(self.reagent, self.molar, temp_c)

    def dispense(self, *, ml: float | None = None, g: float | None = None) -> Dispense:
        """Dispense a requested volume (``ml``) or mass (``g``) of stock.

        Raises:
            ValueError: neither or both amounts, a negative one, or more than ``max_ml``.
        """
        if (ml is None) == (g is None):
            raise ValueError("dispense: give exactly one of ml= or g=")
        rho = self.density_g_ml()
        req_ml = ml if ml is not None else g / rho
        if not (math.isfinite(req_ml) and 0 <= req_ml <= self.max_ml):
            raise ValueError(f"dispense: amount must be 0 to {self.max_ml} mL, got {req_ml!r} mL")
        if self.clogged:
            return Dispense(self.reagent.name, req_ml, 0.0, 0.0, self.molar, True)
        factor = max(0.0, 1.0 + self.bias + self._rng.normal(0.0, self.rel_error_sd))
        out_ml = req_ml * factor
        return Dispense(self.reagent.name, req_ml, out_ml, out_ml * rho, self.molar, False)
