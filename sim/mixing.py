"""How far an addition has mixed: what the liquid at the probe actually is.

An addition does not make the beaker homogeneous at once. The model keeps one number, the
homogeneity ``h`` in [0, 1] of the beaker since the last addition, and says that the liquid at the
probe has the molalities

    local = (1 - h) * before + h * after

where ``before`` is what the probe sat in just before the addition and ``after`` is the well-mixed
result. ``h`` relaxes to 1 first-order, ``1 - h(t) = exp(-t / tau)``, with a short ``tau`` while a
stirrer runs (a magnetic bar mixes 50 mL in seconds) and a long one without (density-driven
convection and diffusion: minutes). A reading of an unstirred beaker right after a dose is
therefore wrong and drifts toward the true value, which is why the safety gate forbids measuring
an unstirred solution.

pH is computed from the blended composition (not by averaging pH values), so a blend of an acid
and a buffer reads like the chemistry says it should.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.chemistry import Solution

#: Homogeneity is quantised to this step before a blend is solved, so a probe polled every physics
#: step re-runs PHREEQC at most ~1000 times per addition (and the chemistry cache catches repeats).
_H_STEP = 1e-3


@dataclass(frozen=True, kw_only=True)
class MixingParams:
    """Time constants of the mixing model.

    Attributes:
        stirred_tau_s: 1/e time of homogenisation with the stirrer on, s.
        unstirred_tau_s: 1/e time without stirring (convection + diffusion), s.
        mixed_homogeneity: ``h`` at or above which the beaker counts as mixed (dimensionless).
    """

    stirred_tau_s: float = 3.0
    unstirred_tau_s: float = 300.0
    mixed_homogeneity: float = 0.99

    def __post_init__(self) -> None:
        if not (self.stirred_tau_s > 0 and self.unstirred_tau_s > 0):
            raise ValueError("mixing time constants must be > 0 s")
        if not 0.0 < self.mixed_homogeneity <= 1.0:
            raise ValueError("mixed_homogeneity must be in (0, 1]")


class MixingState:
    """Homogeneity of one vessel's contents since its last addition.

    Usage by the Lab, per vessel::

        before = solution.copy()
        solution.add("HCl", molar=0.1, g=2.0)
        mixing.add(before)
        ...
        mixing.advance(dt_s, stirring=stirrer_on)
        ph_at_probe = mixing.local_ph(solution)
    """

    def __init__(self, params: MixingParams | None = None) -> None:
        self.params = params or MixingParams()
        self._before: Solution | None = None
        self._h = 1.0
        self._last: tuple[tuple, float, Solution] | None = None

    @property
    def homogeneity(self) -> float:
        """Homogeneity ``h`` since the last addition, 0 (just added) to 1 (fully mixed)."""
        return self._h

    @property
    def is_mixed(self) -> bool:
        """True once ``h`` has reached ``params.mixed_homogeneity``."""
        return self._h >= self.params.mixed_homogeneity

    def add(self, before: Solution) -> None:
        """Record an addition; ``before`` is the vessel's solution just before it.

        If the previous addition had not mixed in yet, the new reference is what the probe was
        sitting in (the partial blend), not the well-mixed pre-addition solution.
        """
        ref = before.copy() if self._before is None or self.is_mixed else self.local_solution(before)
        self._before = ref
        self._h = 0.0
        self._last = None

    def advance(self, dt_s: float, stirring: bool) -> float:
        """Let ``dt_s`` seconds pass, stirred or not; returns the new homogeneity."""
        if dt_s < 0 or not math.isfinite(dt_s):
            raise ValueError(f"dt_s must be a finite number >= 0 s, got {dt_s!r}")
        tau = self.params.stirred_tau_s if stirring else self.params.unstirred_tau_s
        self._h = 1.0 - (1.0 - self._h) * math.exp(-dt_s / tau)
        return self._h

    def time_to_mix_s(self, stirring: bool) -> float:
        """Seconds until ``is_mixed`` at the given stirring state (0 if already mixed)."""
        if self.is_mixed:
            return 0.0
        tau = self.params.stirred_tau_s if stirring else self.params.unstirred_tau_s
        return tau * math.log((1.0 - self._h) / (1.0 - self.params.mixed_homogeneity))

    def local_solution(self, current: Solution) -> Solution:
        """The liquid at the probe, given the vessel's well-mixed ``current`` solution."""
        if self._before is None or self._h >= 1.0 - _H_STEP / 2:
            return current
        h = round(self._h / _H_STEP) * _H_STEP
        key = current.fingerprint
        if self._last is not None and self._last[0] == key and self._last[1] == h:
            return self._last[2]
        local = self._before.blend(current, h)
        self._last = (key, h, local)
        return local

    def local_ph(self, current: Solution) -> float:
        """pH at the probe."""
        return self.local_solution(current).ph

    def local_ec_us_cm(self, current: Solution) -> float:
        """Conductivity at the probe, compensated to 25 C, uS/cm."""
        return self.local_solution(current).ec_us_cm
