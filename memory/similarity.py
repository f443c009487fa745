"""How alike two lab conditions (and two payloads) are.

State similarity is what makes retrieval *state-paired*: two records with the same text but
taken at initial pH 6.8 and 8.5 must rank by how close they are to the lab in front of us.
Numeric features use a Gaussian kernel with a per-feature scale (the distance at which
similarity has dropped to exp(-1/2) ~ 0.61); strings must match exactly.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

#: Per-feature kernel scales, in the feature's own unit. A pH unit is a lot; 0.5 pH apart is
#: "similar but not the same" beaker. Unknown numeric features fall back to `relative_scale`.
FEATURE_SCALES: dict[str, float] = {
    "initial_ph": 0.5,
    "target_ph": 0.3,
    "ph": 0.5,
    "initial_ec_us_cm": 60.0,
    "target_ec_us_cm": 40.0,
    "ec_us_cm": 60.0,
    "target_g": 5.0,
    "mass_g": 10.0,
    "volume_ml": 10.0,
    "temperature_c": 5.0,
    "concentration_m": 0.02,
}
#: Fallback scale: 10 % of the query's magnitude, at least `MIN_SCALE`.
RELATIVE_SCALE = 0.10
MIN_SCALE = 1.0


def feature_scale(name: str, value: float) -> float:
    """Kernel scale for numeric feature `name` queried at `value`."""
    scale = FEATURE_SCALES.get(name)
    if scale is not None:
        return scale
    return max(MIN_SCALE, abs(value) * RELATIVE_SCALE)


def is_numeric(value: Any) -> bool:
    """True for ints and floats (bools are categorical: 'stirred' True/False must match)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def categorical(value: Any) -> str:
    """The string form categorical features are compared and stored in."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def feature_similarity(name: str, query: Any, record: Any) -> float:
    """Similarity in [0, 1] of one feature; a record lacking the feature scores 0."""
    if record is None:
        return 0.0
    if is_numeric(query):
        if not is_numeric(record):
            return 0.0
        z = (float(record) - float(query)) / feature_scale(name, float(query))
        return math.exp(-0.5 * z * z)
    return 1.0 if categorical(record) == categorical(query) else 0.0


def state_similarity(query: Mapping[str, Any], condition: Mapping[str, Any]) -> float:
    """Mean per-feature similarity over the *query's* features, in [0, 1].

    Averaging over the query (not the union) means a record is not penalised for carrying
    extra detail the caller did not ask about. An empty query is neutral (1.0).
    """
    query = {k: v for k, v in query.items() if v is not None}  # an unknown reading says nothing
    if not query:
        return 1.0
    total = sum(feature_similarity(k, v, condition.get(k)) for k, v in query.items())
    return total / len(query)


def weakest_feature_similarity(a: Mapping[str, Any], b: Mapping[str, Any]) -> float:
    """Smallest per-feature similarity over the features both conditions carry (1.0 if none).

    Maintenance merges records only when *every* shared feature agrees: a mean would let four
    matching features hide an initial pH three units away.
    """
    shared = [k for k in a.keys() & b.keys() if a[k] is not None and b[k] is not None]
    return min((feature_similarity(k, a[k], b[k]) for k in shared), default=1.0)


def categorical_conflict(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """True if a string feature both conditions carry differs (other reagent, other lab)."""
    for key, va in a.items():
        vb = b.get(key)
        if va is None or vb is None or is_numeric(va) or is_numeric(vb):
            continue
        if categorical(va) != categorical(vb):
            return True
    return False


#: Relative tolerance under which two numeric payload values say the same thing.
PAYLOAD_SAME_RTOL = 0.02
#: Relative difference beyond which two payload values contradict each other.
PAYLOAD_CONTRADICT_RTOL = 0.25


#: Payload key an extractor may set to its own contradiction tolerance (relative), when it
#: knows how precise its estimate is: an effective reagent strength fitted to +-3 % should not
#: merge with one 20 % off (a new bottle). The smaller of the two payloads' values applies.
PAYLOAD_RTOL_KEY = "_rtol"


def contradiction_rtol(a: Mapping[str, Any], b: Mapping[str, Any]) -> float:
    """Relative difference beyond which `a` and `b` contradict (``_rtol`` or the default)."""
    declared = [float(p[PAYLOAD_RTOL_KEY]) for p in (a, b) if is_numeric(p.get(PAYLOAD_RTOL_KEY))]
    return min(declared) if declared else PAYLOAD_CONTRADICT_RTOL


def compared(payload: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a payload that says what the experience *is*.

    Top-level keys starting with ``_`` are informational (the error a dose reached, how many
    doses it took, a tolerance): stored, merged and shown, but never compared, so two trials
    that found the same reagent strength agree even though their residual errors differ.
    """
    return {k: v for k, v in payload.items() if not str(k).startswith("_")}


def payload_agreement(a: Mapping[str, Any], b: Mapping[str, Any]) -> str:
    """Compare two payloads over the keys they share.

    Nested dicts and lists compare leaf by leaf (``total_g.HCl``, ``gains.0``); top-level keys
    starting with ``_`` are left out (see `compared`).
    Returns ``"same"`` (every shared value equal within 2 %), ``"similar"`` (numeric values
    within 25 %, or the payloads' ``_rtol``; strings equal), ``"contradicts"`` (a shared value
    differs beyond that) or ``"unrelated"`` (no shared scalar keys).
    """
    rtol = contradiction_rtol(a, b)
    a, b = flatten(compared(a)), flatten(compared(b))
    shared = [k for k in a.keys() & b.keys() if _scalar(a[k]) and _scalar(b[k])]
    if not shared:
        return "unrelated"
    worst = 0.0
    for key in shared:
        va, vb = a[key], b[key]
        if is_numeric(va) and is_numeric(vb):
            denom = max(abs(float(va)), abs(float(vb)), 1e-9)
            worst = max(worst, abs(float(va) - float(vb)) / denom)
        elif categorical(va) != categorical(vb):
            return "contradicts"
    if worst <= min(PAYLOAD_SAME_RTOL, rtol):
        return "same"
    if worst <= rtol:
        return "similar"
    return "contradicts"


def flatten(value: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Leaves of nested dicts/lists keyed by dotted path: {"total_g": {"HCl": 1.2}} -> {"total_g.HCl": 1.2}."""
    out: dict[str, Any] = {}
    for key, item in value.items():
        path = f"{prefix}{key}"
        if isinstance(item, Mapping):
            out.update(flatten(item, path + "."))
        elif isinstance(item, (list, tuple)):
            out.update(flatten({str(i): v for i, v in enumerate(item)}, path + "."))
        else:
            out[path] = item
    return out


def _scalar(value: Any) -> bool:
    return isinstance(value, (int, float, str, bool))
