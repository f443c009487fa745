"""Ebbinghaus-style soft forgetting, counted in trials rather than days.

Retention after `n` trials without a useful use is ``R(n) = exp(-n / S)``; the strength
``S = BASE_STRENGTH * (1 + reinforcements)`` grows each time the record is confirmed, so
well-tested experience fades slowly and a one-off fades fast. Each maintained trial in which a
record was not useful costs it ``DECAY_RATE * (1 - R(n))`` score: almost nothing right after a
use, approaching `DECAY_RATE` per trial once the memory has faded. The decay is a pure function
of (n, reinforcements), so the curve is deterministic and testable, and a record whose score
falls below zero is deleted by the bank.

With the defaults a fresh record (score 1.0, no reinforcement) survives 6 unused trials and is
deleted after the 7th; one reinforced twice (S = 9) keeps going for far longer.
"""

from __future__ import annotations

import math

#: Strength, in trials, of a record that has never been reinforced.
BASE_STRENGTH = 3.0
#: Largest score a record can lose to forgetting in one trial.
DECAY_RATE = 0.25


def strength(reinforcements: int) -> float:
    """Forgetting strength S in trials: grows linearly with the reinforcement count."""
    return BASE_STRENGTH * (1 + max(0, reinforcements))


def retention(trials_since_useful: int, reinforcements: int) -> float:
    """Retention R in (0, 1] after `trials_since_useful` trials without a useful use."""
    return math.exp(-max(0, trials_since_useful) / strength(reinforcements))


def decay(trials_since_useful: int, reinforcements: int) -> float:
    """Score lost (>= 0) in the trial that brings the gap to `trials_since_useful`."""
    return DECAY_RATE * (1.0 - retention(trials_since_useful, reinforcements))


def score_after_unused(score: float, trials: int, reinforcements: int) -> float:
    """Score after `trials` consecutive unused trials, starting right after a useful use."""
    for n in range(1, trials + 1):
        score -= decay(n, reinforcements)
    return score
