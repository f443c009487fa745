"""An edit checked against the agent's own chemistry model before a person sends it.

The agent's model (:mod:`agents.chemistry_model`: PHREEQC on a phosphate-buffered sample, fitted
to the last pH and EC reading, reagents at their label strength) predicts where a dose takes the
pH. When an edited acid or base dose lands far from where the proposal's dose lands and well past
the goal, the edit dialog says so before the edit is sent. It is the agent's guess, not the lab:
the warning says that too. Textual-free.
"""

from __future__ import annotations

from typing import Any, Mapping

#: A dose whose predicted pH misses the goal by more than this (beyond its tolerance) is flagged.
FAR_PH = 1.0


def _dose(action: Mapping[str, Any] | None, env: Mapping[str, Any]) -> tuple[str, float] | None:
    """(reagent, grams) of an acid or base dose, or None."""
    if not isinstance(action, Mapping) or action.get("action") not in ("dispense", "pour", "add_reagent"):
        return None
    args = action.get("args") or {}
    reagent = args.get("reagent")
    if reagent is None:
        for key in ("source", "tube", "station"):
            item = env.get(str(args.get(key))) if args.get(key) is not None else None
            if isinstance(item, Mapping) and item.get("reagent"):
                reagent = item["reagent"]
                break
    grams = args.get("mass_g")
    if reagent not in ("HCl", "NaOH") or not isinstance(grams, (int, float)) or isinstance(grams, bool) or grams < 0:
        return None
    return str(reagent), float(grams)


def _label_molar(env: Mapping[str, Any], reagent: str) -> float | None:
    for item in env.values():
        if isinstance(item, Mapping) and item.get("kind") == "station" and item.get("reagent") == reagent and item.get("label_molar"):
            return float(item["label_molar"])
    return None


def edit_warning(proposed: Mapping[str, Any] | None, edited: Mapping[str, Any] | None, state: Mapping[str, Any] | None,
                 goal: Mapping[str, Any] | None) -> str | None:
    """A sentence when ``edited`` doses far beyond what the chemistry model says the goal needs, else None."""
    env = (state or {}).get("E") or {}
    dose = _dose(edited, env)
    beaker = env.get("beaker") or {}
    ph0, ec0 = beaker.get("last_ph"), beaker.get("last_ec_us_cm")
    if dose is None or not goal or goal.get("target_ph") is None or ph0 is None:
        return None
    reagent, grams = dose
    label = _label_molar(env, reagent)
    if label is None:
        return None
    from agents.chemistry_model import SampleModel

    model = SampleModel(water_g=float(beaker.get("liquid_mass_g") or 50.0))
    try:
        if ec0 is not None:
            model.fit_buffer(float(ph0), float(ec0))
        predicted = model.predict_ph({reagent: grams}, {reagent: label})
        before = proposed_dose = None
        prop = _dose(proposed, env)
        if prop is not None and prop[0] == reagent:
            proposed_dose = prop[1]
            before = model.predict_ph({reagent: proposed_dose}, {reagent: label})
    except Exception:  # noqa: BLE001 - the model could not say: no warning rather than a wrong one
        return None
    target, tol = float(goal["target_ph"]), float(goal.get("ph_tolerance", 0.2))
    miss = abs(predicted - target) - tol
    if miss <= FAR_PH:
        return None
    if before is not None and (abs(before - target) - tol >= miss or abs(predicted - before) <= FAR_PH):
        return None  # the edit lands no further off, or near where the proposal lands
    proposal = f"; the proposed {proposed_dose:g} g gives pH {before:.2f}" if before is not None else ""
    return (f"far beyond what the agent's chemistry model expects: {grams:g} g {reagent} takes pH {float(ph0):.2f} to about {predicted:.2f}"
            f"{proposal}; the goal is pH {target:.2f} +- {tol:.2f}. (The model's guess from the last reading, not the lab: "
            f"preview it with F5 to see the lab copy's answer.)")
