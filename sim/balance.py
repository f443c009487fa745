"""The precision balance: what its display shows for the load MuJoCo puts on its pan.

The physics supplies the gross load each step (contact forces, a falling stream's impact, spill
on the pan). The model adds the weighing filter's lag (normal or dosing mode), repeatability
noise, 0.01 g quantisation, the display's update interval, the stability flag and overload. All
randomness comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim.lag import lowpass

#: Standard gravity, m/s2.
G_M_S2 = 9.80665


def stream_impact_g(flow_g_s: float, fall_height_m: float) -> float:
    """Extra apparent load from a falling stream, g.

    The momentum flux of a stream hitting the pan, ``mdot * sqrt(2 g h)``, expressed in grams of
    force. It appears while the stream lands (at the start of a pour, before the liquid that has
    already arrived accounts for it, and it vanishes at the end): a balance read mid-pour
    over-reads by this much.
    """
    if flow_g_s <= 0 or fall_height_m <= 0:
        return 0.0
    return flow_g_s * math.sqrt(2.0 * G_M_S2 * fall_height_m) / G_M_S2


@dataclass(frozen=True, kw_only=True)
class BalanceSpec:
    """A precision balance with 0.01 g readability.

    Attributes:
        capacity_g: Maximum load; above it (plus 9 digits) the display shows overload.
        readability_g: Display digit, g.
        repeatability_g: Repeatability as a +/- band, g; the noise sd is half of it.
        lag_tau_s: Time constant of the weighing filter in normal mode, s (per lab: profile).
        dosing_tau_s: Time constant in dosing mode (faster, noisier response), s.
        display_interval_s: How often the display updates, s.
        stable_window_s: The reading must stay within one digit this long to be flagged stable, s.
    """

    capacity_g: float = 620.0
    readability_g: float = 0.01
    repeatability_g: float = 0.01
    lag_tau_s: float = 0.35
    dosing_tau_s: float = 0.08
    display_interval_s: float = 0.1
    stable_window_s: float = 1.0


@dataclass(frozen=True)
class BalanceReading:
    """What the balance shows.

    Attributes:
        value_g: Displayed net mass, g; ``None`` while overloaded.
        stable: The stability indicator.
        overloaded: Gross load beyond capacity.
    """

    value_g: float | None
    stable: bool
    overloaded: bool


class Balance:
    """An electronic balance fed the true pan load every physics step.

    Args:
        rng: Source of repeatability noise.
        spec: Instrument constants.
    """

    FILTER_MODES = ("normal", "dosing")

    def __init__(self, rng: np.random.Generator, spec: BalanceSpec | None = None) -> None:
        self.spec = spec or BalanceSpec()
        self._rng = rng
        self._filtered_g = 0.0
        self._tare_g = 0.0
        self._mode = "normal"
        self._since_display_s = math.inf
        self._display_g = 0.0
        n = max(1, round(self.spec.stable_window_s / self.spec.display_interval_s))
        self._history: deque[float] = deque(maxlen=n + 1)
        self._steady = False  # the history is full and within one digit (changes with it only)
        self._overload_g = self.spec.capacity_g + 9 * self.spec.readability_g
        self._reading = BalanceReading(0.0, False, False)

    @property
    def filter_mode(self) -> str:
        """``"normal"`` or ``"dosing"``."""
        return self._mode

    def set_filter_mode(self, mode: str) -> None:
        """Select the weighing filter; dosing reacts faster while liquid is added."""
        if mode not in self.FILTER_MODES:
            raise ValueError(f"unknown filter mode {mode!r}; valid: {', '.join(self.FILTER_MODES)}")
        self._mode = mode

    def settle(self, load_g: float) -> None:
        """Start from a steady ``load_g`` on the pan (a balance that has been on for a while)."""
        self._filtered_g = float(load_g)

    def tare(self) -> None:
        """Zero the display on the present (filtered) load."""
        self._tare_g = self._filtered_g
        self._history.clear()
        self._steady = False
        self._display_g = self._quantise(self._filtered_g - self._tare_g)
        self._reading = BalanceReading(self._display_g, False, self._reading.overloaded)

    def _quantise(self, x: float) -> float:
        d = self.spec.readability_g
        return round(round(x / d) * d, 6)

    def step(self, load_g: float, dt_s: float) -> BalanceReading:
        """Advance by ``dt_s`` with ``load_g`` (gross, g, including stream impact) on the pan."""
        spec = self.spec
        tau = spec.lag_tau_s if self._mode == "normal" else spec.dosing_tau_s
        self._filtered_g = lowpass(self._filtered_g, load_g, dt_s, tau)
        overloaded = self._filtered_g > self._overload_g
        self._since_display_s += dt_s
        shown = False
        if self._since_display_s >= spec.display_interval_s:
            shown = True
            self._since_display_s = 0.0
            noise_sd = spec.repeatability_g / 2.0
            if self._mode == "dosing":
                noise_sd *= 2.0  # less averaging, more noise: the price of a fast response
            raw = self._filtered_g - self._tare_g + self._rng.normal(0.0, noise_sd)
            self._display_g = self._quantise(raw)
            history = self._history
            history.append(self._display_g)
            self._steady = len(history) == history.maxlen and max(history) - min(history) <= spec.readability_g + 1e-9
        stable = not overloaded and self._steady
        r = self._reading
        # A new record only when something shown changed (between display updates the digits
        # stand still); tare() sets its own.
        if shown or r.stable != stable or r.overloaded != overloaded or r.value_g is not (None if overloaded else self._display_g):
            self._reading = BalanceReading(None if overloaded else self._display_g, stable, overloaded)
        return self._reading

    @property
    def reading(self) -> BalanceReading:
        """The latest reading."""
        return self._reading
