"""What the balance shows of a pour: the robot's only sensing of the flow it controls.

``BalanceWatch`` turns the balance's readings into grams poured, a low-passed flow (the PD's
D term), the peak flow and the tilt at which the flow began; ``FlowGainEstimator`` fits the
liquid's flow gain near the pouring tilt (adaptive PD's model, and reported by every pour).
"""

from __future__ import annotations

from collections import deque

import numpy as np

RATE_FILTER_S = 0.15  # time constant of the balance-rate estimate behind the D term, s
#: How late the balance shows a change of flow, s: the stream's fall (~0.1 s), the balance's
#: filter and display (~0.1 s) and the rate filter above. What adaptive PD designs against.
FLOW_LATENCY_S = 0.3
#: Adaptive PD's design: the flow loop (tilt -> flow, closed by the D term) crosses over at
#: 1 / (2 x latency) (about 60 degrees of phase margin against a pure delay), and the mass loop
#: is four times slower than the flow loop (the usual separation of a cascade).
ADAPT_FLOW_BANDWIDTH_S = 1.0 / (2.0 * FLOW_LATENCY_S)
ADAPT_SEPARATION = 4.0
ADAPT_MIN_FLOW_G_S = 0.5  # flow the balance must show before a sample enters the fit, g/s
ADAPT_MIN_SAMPLES = 10


class FlowGainEstimator:
    """Online least squares of the flow the balance shows against the tilt ``FLOW_LATENCY_S``
    earlier, ``q = b (theta - theta_0)``, with forgetting: the liquid's flow gain b (g/s per rad)
    near the tilt being poured at. Adaptive PD's only model; it starts empty every pour.
    """

    def __init__(self, forgetting: float = 0.98) -> None:
        self.lam = forgetting
        self.p = np.eye(2) * 1e4
        self.w = np.zeros(2)
        self.samples = 0

    def add(self, tilt_rad: float, flow_g_s: float) -> None:
        x = np.array([tilt_rad, 1.0])
        px = self.p @ x
        k = px / (self.lam + x @ px)
        self.w = self.w + k * (flow_g_s - x @ self.w)
        self.p = (self.p - np.outer(k, px)) / self.lam
        self.samples += 1

    @property
    def gain_g_s_rad(self) -> float | None:
        """The fitted flow gain, g/s per rad; None until the fit has enough samples."""
        if self.samples < ADAPT_MIN_SAMPLES or self.w[0] <= 1.0:
            return None
        return float(self.w[0])

    def gains(self) -> tuple[float, float] | None:
        """(kp, kd) that place the flow loop at ``ADAPT_FLOW_BANDWIDTH_S`` and the mass loop
        ``ADAPT_SEPARATION`` times slower, for the fitted flow gain; None without a fit."""
        b = self.gain_g_s_rad
        if b is None:
            return None
        kd = ADAPT_FLOW_BANDWIDTH_S / b
        return kd * ADAPT_FLOW_BANDWIDTH_S / ADAPT_SEPARATION, kd


class BalanceWatch:
    """What the balance has shown of this pour: the robot's only sensing of the flow.

    The balance shows a change of flow ``FLOW_LATENCY_S`` late, so the watch keeps the commanded
    tilt of that long ago: the tilt at which the liquid now arriving left the lip.
    """

    def __init__(self, zero_g: float, latency_ticks: int) -> None:
        self.zero_g = zero_g  # the reading before the pour, g
        self.reading_g = 0.0  # poured so far, by the balance, g
        self.rate_g_s = 0.0  # low-passed rate of the reading: the PD's D term, g/s
        self.flow_peak_g_s = 0.0
        self.onset_tilt_rad: float | None = None  # tilt at which the first liquid left the lip
        self._tilts: deque[float] = deque([0.0], maxlen=latency_ticks)

    @property
    def tilt_then_rad(self) -> float:
        """The commanded tilt ``FLOW_LATENCY_S`` ago, rad."""
        return self._tilts[0]

    def record_tilt(self, theta: float) -> None:
        self._tilts.append(theta)

    def read(self, value_g: float | None, dt: float) -> float:
        """Take this tick's balance value (None while it is not readable); returns grams poured."""
        reading = self.reading_g if value_g is None else value_g - self.zero_g
        self.rate_g_s += (((reading - self.reading_g) / dt) - self.rate_g_s) * min(1.0, dt / RATE_FILTER_S)
        self.reading_g = reading
        if self.onset_tilt_rad is None and reading > 0.05:
            # The first liquid the balance sees left the lip FLOW_LATENCY_S ago: the tilt then is
            # where the flow began (at the tilt now, a fast wrist is well past it).
            self.onset_tilt_rad = self.tilt_then_rad
        self.flow_peak_g_s = max(self.flow_peak_g_s, self.rate_g_s)
        return reading


__all__ = ["ADAPT_MIN_FLOW_G_S", "FLOW_LATENCY_S", "BalanceWatch", "FlowGainEstimator"]
