"""First-order lag: how an instrument's reading follows the truth it is fed.

The balance's weighing filter and the pH/EC electrode both respond as first-order lags; their
time constants are often quoted as a t95 response time.
"""

from __future__ import annotations

import math


def lowpass(y: float, x: float, dt_s: float, tau_s: float) -> float:
    """One exact step of a first-order lag (stable for any dt)."""
    if tau_s <= 0:
        return x
    return x + (y - x) * decay(dt_s, tau_s)


_DECAYS: dict[tuple[float, float], float] = {}


def decay(dt_s: float, tau_s: float) -> float:
    """``exp(-dt_s / tau_s)``, remembered: the instruments tick with the same few (dt, tau)
    pairs 50 times a lab second."""
    key = (dt_s, tau_s)
    k = _DECAYS.get(key)
    if k is None:
        if len(_DECAYS) > 4096:
            _DECAYS.clear()
        k = _DECAYS[key] = math.exp(-dt_s / tau_s)
    return k


def t95_to_tau(t95_s: float) -> float:
    """First-order time constant from a t95 response time: t95 = tau * ln(20), s."""
    return t95_s / math.log(20.0)
