"""ReAct stepping: doses from the raw readings alone, with no structured state and no model.

What ReAct may see is the raw (action, feedback) history; these functions read it (the last
reading, the balance, what the gripper holds) and step a secant on (cumulative dose, reading).
"""

from __future__ import annotations

from typing import Any

from agents.goals import Goal
from agents.state import Reading

# ReAct's first probe dose of a reagent, g (2 % of the sample): no model says how much to use.
REACT_PROBE_DOSE_G = 1.0
REACT_SECANT_DAMPING = 0.8
REACT_SALT_PROBE_FRACTION = 0.4
REACT_MAX_STEP_RATIO = 3.0


def react_dose(goal: Goal, history: list[dict[str, Any]], ph: float, ec: float | None) -> tuple[str, float, dict[str, Any]]:
    """Step by step on the raw readings alone: a secant on (cumulative dose, reading).

    pH first (acid or base), then, for phec, EC with the salt. Without two readings that a
    dose of this reagent measurably moved, a probe dose: ``REACT_PROBE_DOSE_G`` at first,
    doubled each time the last one moved nothing (a strong buffer, or a dose that did not
    arrive: ReAct cannot tell which).
    """
    ph_ok = abs(ph - goal.target_ph) <= goal.ph_tolerance * 0.75
    if goal.task == "phec" and ph_ok and ec is not None and ec < goal.target_ec_us_cm - goal.ec_tolerance_us_cm * 0.75:
        reagent, value, target, quantity, eps = "KCl", float(ec), float(goal.target_ec_us_cm), "ec", 3.0
    else:
        reagent, value, target, quantity, eps = ("HCl" if ph > goal.target_ph else "NaOH"), ph, goal.target_ph, "ph", 0.03
    points = raw_points(history, quantity)
    why: dict[str, Any] = {quantity: value, "points": points[-3:]}
    below = [p for p in points if p[1] < target]
    above = [p for p in points if p[1] > target]
    if quantity == "ph" and below and above:
        # Overshot once: the target is bracketed. Regula falsi between the closest readings
        # on either side (the curve is monotonic in the signed dose), no more straight lines.
        lo, hi = max(below, key=lambda p: p[1]), min(above, key=lambda p: p[1])
        c_star = lo[0] + (target - lo[1]) * (hi[0] - lo[0]) / (hi[1] - lo[1])
        step = c_star - points[-1][0]
        why["bracket"] = [lo, hi]
        return ("NaOH" if step > 0 else "HCl"), abs(step), why
    return reagent, _secant_or_probe(points, reagent, value, target, quantity, eps, why), why


def _secant_or_probe(points: list[tuple[float, float]], reagent: str, value: float, target: float, quantity: str, eps: float, why: dict[str, Any]) -> float:
    """Grams of the next dose: a damped secant step through the last move, else a probe."""
    # Readings that differ in this reagent's cumulative dose, in order.
    moves = [(a, b) for a, b in zip(points, points[1:]) if abs(b[0] - a[0]) > 1e-9 and abs(b[1] - a[1]) > eps]
    last_probe = next((abs(b[0] - a[0]) for a, b in reversed(list(zip(points, points[1:]))) if abs(b[0] - a[0]) > 1e-9), None)
    if moves:
        (d0, v0), (d1, v1) = moves[-1]
        slope = (v1 - v0) / (d1 - d0)  # reading per signed g (acid negative)
        step = (target - value) / slope
        sign = -1.0 if reagent == "HCl" else 1.0
        grams = step * sign if step * sign > 0 else REACT_PROBE_DOSE_G / 2
        # A titration curve bends: a straight line through two points overshoots. Aim short
        # and never step more than a few times the largest dose seen so far.
        largest = max(abs(b[0] - a[0]) for a, b in zip(points, points[1:]))
        why["secant_slope"] = round(slope, 4)
        return min(grams * REACT_SECANT_DAMPING, REACT_MAX_STEP_RATIO * largest)
    if last_probe is not None:
        why["probe"] = "the last dose moved nothing measurable: doubled"
        return 2.0 * last_probe
    # EC cannot be brought back down: probe the salt more carefully than an acid.
    why["probe"] = "first dose of this reagent"
    return REACT_PROBE_DOSE_G * (REACT_SALT_PROBE_FRACTION if quantity == "ec" else 1.0)


def raw_balance(history: list[dict[str, Any]]) -> float | None:
    """The last balance reading in the raw feedback (ReAct keeps no state)."""
    for h in reversed(history):
        if h.get("feedback", {}).get("balance_g") is not None:
            return float(h["feedback"]["balance_g"])
    return 0.0 if not history else None


def raw_holding(history: list[dict[str, Any]]) -> str | None:
    """What the gripper reported holding after the last dispatched action."""
    for h in reversed(history):
        fb = h.get("feedback", {})
        if "holding" in fb:
            return fb["holding"]
    return None


def raw_points(history: list[dict[str, Any]], quantity: str) -> list[tuple[float, float]]:
    """(cumulative signed grams, reading) at each raw measurement: for ``ph`` the acid (negative)
    and base poured so far, for ``ec`` the salt. Poured means what the pour's feedback says
    arrived (the balance), else what was asked."""
    points: list[tuple[float, float]] = []
    cum, reagent = 0.0, None
    key = "ph" if quantity == "ph" else "ec_us_cm"
    for h in history:
        act, fb = h.get("action", {}), h.get("feedback", {})
        if not h.get("ok"):
            continue
        if act.get("action") == "dispense":
            reagent = act["args"].get("reagent")
        elif act.get("action") == "pour":
            grams = float(fb["delivered_g"]) if fb.get("delivered_g") is not None else float(act["args"].get("mass_g", 0.0))
            if quantity == "ph" and reagent in ("HCl", "NaOH"):
                cum += (-1.0 if reagent == "HCl" else 1.0) * grams
            elif quantity == "ec" and reagent == "KCl":
                cum += grams
        elif act.get("action") == "measure" and fb.get(key) is not None:
            points.append((round(cum, 4), float(fb[key])))
    return points


def latest_raw_reading(history: list[dict[str, Any]]) -> Reading | None:
    """The last measurement, if nothing was poured after it (raw history only)."""
    for h in reversed(history):
        if not h.get("ok"):
            continue
        name = h["action"].get("action")
        if name == "pour" and float(h["feedback"].get("delivered_g", 1.0)) >= 0.02:
            return None
        if name == "measure" and h["feedback"].get("ph") is not None:
            return Reading(ph=h["feedback"]["ph"], ec_us_cm=h["feedback"].get("ec_us_cm"))
    return None
