"""Fault injection: when the lab misbehaves, decided deterministically from a seed.

The Lab asks the injector at each *opportunity* for a fault (a grasp could drop its object, a
sensor read could stick or go missing, a trial could start with a drifting meter, a dispense could
clog) and reports what fired as a dispatch fault. Each fault kind draws from its own random
stream, so asking more often for one kind never changes when another fires.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from enum import Enum
from typing import Mapping

import numpy as np


class FaultKind(str, Enum):
    """The faults the lab can inject."""

    DROPPED_OBJECT = "dropped_object"
    STUCK_READING = "stuck_reading"
    MISSING_READING = "missing_reading"
    METER_DRIFT = "meter_drift"
    CLOGGED_DISPENSER = "clogged_dispenser"


@dataclass(frozen=True, kw_only=True)
class FaultConfig:
    """Fault probabilities and forced triggers.

    Attributes:
        dropped_object_p: Chance per grasped transport that the object slips, 1.
        stuck_reading_p: Chance per sensor read that the value freezes at the last one, 1.
        missing_reading_p: Chance per sensor read that no value comes back, 1.
        meter_drift_p: Chance per trial that the pH meter drifts, 1.
        meter_drift_ph_per_h: How fast a drifting meter drifts, pH/h.
        clogged_dispenser_p: Chance per dispense that the dispenser clogs, 1.
        triggers: Fault kind (value) -> opportunity numbers (1-based) at which it fires for
            sure, for tests and scripted demonstrations.
    """

    dropped_object_p: float = 0.0
    stuck_reading_p: float = 0.0
    missing_reading_p: float = 0.0
    meter_drift_p: float = 0.0
    meter_drift_ph_per_h: float = 0.3
    clogged_dispenser_p: float = 0.0
    triggers: Mapping[str, tuple[int, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for kind in FaultKind:
            p = self.probability(kind)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{kind.value}_p must be in [0, 1], got {p}")
        valid = {k.value for k in FaultKind}
        for name in self.triggers:
            if name not in valid:
                raise ValueError(f"unknown fault {name!r} in triggers; valid: {', '.join(sorted(valid))}")

    def probability(self, kind: FaultKind) -> float:
        """Chance per opportunity of ``kind``."""
        return float(getattr(self, f"{FaultKind(kind).value}_p"))

    @classmethod
    def none(cls) -> "FaultConfig":
        """No faults at all."""
        return cls()


@dataclass(frozen=True)
class Fault:
    """A fault that fired.

    Attributes:
        kind: Which fault.
        opportunity: The 1-based count of opportunities of this kind when it fired.
        context: What the Lab was doing (``"grasp tube_1"``).
        forced: Fired by a trigger rather than by chance.
    """

    kind: FaultKind
    opportunity: int
    context: str = ""
    forced: bool = False

    def to_dict(self) -> dict:
        """JSON-ready form for a dispatch event."""
        return {"kind": self.kind.value, "opportunity": self.opportunity,
                "context": self.context, "forced": self.forced}


class FaultInjector:
    """Decides when each fault fires.

    Args:
        config: Probabilities and triggers.
        seed: Seed; the same seed and the same sequence of checks give the same faults.
    """

    def __init__(self, config: FaultConfig | None, seed: int) -> None:
        self.config = config or FaultConfig()
        self.seed = seed
        self._rngs = {
            k: np.random.default_rng(
                int.from_bytes(hashlib.sha256(f"fault\x1f{seed}\x1f{k.value}".encode()).digest()[:16],
                               "little")
            )
            for k in FaultKind
        }
        self._counts = {k: 0 for k in FaultKind}
        self.history: list[Fault] = []

    def check(self, kind: FaultKind | str, context: str = "") -> Fault | None:
        """One opportunity for ``kind``: returns the fault if it fires, else ``None``."""
        kind = FaultKind(kind)
        self._counts[kind] += 1
        n = self._counts[kind]
        # Draw even when forced, so a trigger does not shift the random stream after it.
        draw = self._rngs[kind].random()
        forced = n in self.config.triggers.get(kind.value, ())
        if not forced and draw >= self.config.probability(kind):
            return None
        fault = Fault(kind, n, context, forced)
        self.history.append(fault)
        return fault

    def opportunities(self, kind: FaultKind | str) -> int:
        """How many times ``kind`` has been checked."""
        return self._counts[FaultKind(kind)]
