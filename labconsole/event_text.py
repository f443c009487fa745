"""Events and outcomes as a person reads them: one line each, no Python dicts (Textual-free).

The Events pane, the status bar and the replay use these, so a live trial and its replay read
the same.
"""

from __future__ import annotations

from typing import Any, Mapping

#: Feedback keys worth a word in the Events pane, with their label and unit.
_FEEDBACK = (("ph", "pH", ""), ("ec_us_cm", "EC", " uS/cm"), ("dispensed_g", "dispensed", " g"), ("poured_g", "poured", " g"),
             ("mass_g", "mass", " g"), ("balance_g", "balance", " g"), ("stirred_s", "stirred", " s"), ("holding", "holding", ""))
#: Arguments that say where the arm goes, not what the action does: left out of the line.
_POSE_ARGS = frozenset({"at", "pose", "tool_pose", "joint_pos", "position"})
#: Arguments whose value speaks for itself (``grasp rod``, ``dispense HCl``).
_BARE_ARGS = frozenset({"object", "target", "location", "reagent", "station", "source", "liquid", "tube"})


def _num(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.3f}".rstrip("0").rstrip(".") if abs(value) < 1000 else f"{value:.0f}"
    if isinstance(value, (list, tuple)):
        return ", ".join(_num(v) for v in value)
    return str(value)


def action_text(action: Mapping[str, Any] | None) -> str:
    """``dispense reagent HCl, mass_g 0.469`` for ``{"action": "dispense", "args": {...}}``."""
    if not isinstance(action, Mapping):
        return str(action)
    args = action.get("args") or {}
    if not isinstance(args, Mapping):
        return f"{action.get('action', '?')} {args}"
    parts = []
    for k, v in args.items():
        if k in _POSE_ARGS:
            continue
        if k in _BARE_ARGS:
            parts.append(_num(v))
        elif k.endswith("_g") and isinstance(v, (int, float)):
            parts.append(f"{_num(v)} g")
        elif k.endswith("_s") and isinstance(v, (int, float)):
            parts.append(f"{_num(v)} s")
        elif k == "quantities":
            parts.append(f"({_num(v)})")
        else:
            parts.append(f"{k} {_num(v)}")
    return f"{action.get('action', '?')}" + (f" {' '.join(parts)}" if parts else "")


def feedback_text(feedback: Mapping[str, Any] | None, action: str | None = None) -> str:
    """The readings a dispatch brought back: ``pH 7.32, EC 225 uS/cm``; the balance only where the
    action changes the mass (dispense, pour, add)."""
    fb = feedback or {}
    out = []
    weighs = action in ("dispense", "pour", "add_reagent", "add", "fill")
    for key, label, unit in _FEEDBACK:
        value = fb.get(key)
        if value is None or key == "balance_g" and (not weighs or "mass_g" in fb or "dispensed_g" in fb or "poured_g" in fb):
            continue
        if key == "holding" and action not in ("grasp", "place", "release"):
            continue
        out.append(f"{label} {_num(value)}{unit}")
    return ", ".join(out)


def summarise(event: Mapping[str, Any]) -> str:
    """One readable line for the Events pane."""
    t, data = event["type"], event.get("data") or {}
    if t == "dispatch":
        took = data.get("lab_time_s")
        took_text = f" ({float(took):.1f} s)" if isinstance(took, (int, float)) else ""
        if not data.get("ok"):
            return f"{action_text(data.get('action'))} -> FAULT {data.get('fault')}: {data.get('message')}{took_text}"
        act = data.get("action") if isinstance(data.get("action"), Mapping) else {}
        seen = feedback_text(data.get("feedback"), act.get("action"))
        return f"{action_text(data.get('action'))} -> ok{': ' + seen if seen else ''}{took_text}"
    if t == "checkpoint":
        return str(data.get("summary", ""))
    if t == "memory":
        reason = data.get("reason") or ""
        return f"{data.get('op')} {data.get('experience_id')}" + (f": {reason}" if reason else "")
    if t == "trial.start":
        return f"{data.get('goal_text')} ({data.get('method')}/{data.get('policy')}, seed {data.get('seed')})"
    if t == "trial.end":
        return outcome_text(data, (data.get("goal") if isinstance(data.get("goal"), Mapping) else None)) + \
            f"; {data.get('gate_intercepts')} gate intercepts, {_num(data.get('lab_time_s'))} s lab time"
    if t == "log":
        return f"{data.get('name', '')}: {data.get('message', '')}"
    if t == "assistance":
        return assistance_text(data)
    return ""


def assistance_text(data: Mapping[str, Any]) -> str:
    """A request for help, or its answer: ``asked for help: move_into_reach station_acid`` /
    ``help move_into_reach station_acid: done by the person at the console (moved it)``."""
    req = data.get("request") if isinstance(data.get("request"), Mapping) else {}
    what = f"{req.get('request', '?')} {req.get('target') or ''}".rstrip()
    if "answer" not in data:
        return f"asked for help: {what}"
    note = data.get("note") or ""
    return f"help {what}: {data.get('answer')} by {data.get('by')}" + (f" ({note})" if note else "")


def _measured(task: str | None, final: Mapping[str, Any]) -> str:
    if task == "pour" or ("mass_g" in final and "ph" not in final):
        return f"{_num(final['mass_g'])} g" if final.get("mass_g") is not None else ""
    parts = []
    if final.get("ph") is not None:
        parts.append(f"pH {float(final['ph']):.2f}")
    if task == "phec" and final.get("ec_us_cm") is not None:
        parts.append(f"EC {float(final['ec_us_cm']):.0f} uS/cm")
    return ", ".join(parts)


def _wanted(goal: Mapping[str, Any] | None) -> str:
    if not goal:
        return ""
    if goal.get("task") == "pour":
        return f"{_num(goal.get('target_mass_g'))} g +- {_num(goal.get('mass_tolerance_g', 0.2))} g"
    text = f"pH {float(goal['target_ph']):.2f} +- {float(goal.get('ph_tolerance', 0.2)):.2f}" if goal.get("target_ph") is not None else ""
    if goal.get("task") == "phec" and goal.get("target_ec_us_cm") is not None:
        text += f", EC {float(goal['target_ec_us_cm']):.0f} +- {float(goal.get('ec_tolerance_us_cm', 30)):.0f} uS/cm"
    return text


def outcome_text(result: Mapping[str, Any] | None, goal: Mapping[str, Any] | None = None, *, error: str | None = None, stopped: bool = False) -> str:
    """The trial's outcome in a few words: ``SUCCESS pH 5.04 in 4 additions`` or ``FAILED: why``."""
    if error:
        first = error.strip().splitlines()[0] if error.strip() else "error"
        return f"FAILED: {first}"
    if not result:
        return "STOPPED" if stopped else "FINISHED"
    final = result.get("final") or {}
    task = result.get("task") or (goal or {}).get("task")
    measured = _measured(task, final)
    adds = result.get("additions")
    in_adds = f" in {adds} addition{'s' if adds != 1 else ''}" if isinstance(adds, int) and task != "pour" else ""
    if result.get("success"):
        return f"SUCCESS {measured}{in_adds}".rstrip()
    wanted = _wanted(goal)
    if stopped:
        why = "stopped from the console"
    elif not measured:
        why = "no final reading"
    else:
        why = f"{measured}, wanted {wanted}" if wanted else f"ended at {measured}"
    steps = result.get("steps")
    return f"FAILED: {why}" + (f" after {steps} steps" if steps else "")


def progress_text(goal: Mapping[str, Any] | None, state: Mapping[str, Any] | None) -> str:
    """How far the trial is from its goal, by the agent's own readings: ``pH 6.34 -> 5.00 (1.34
    to go)``, ``EC 217 -> 300 (83 to go)``, ``12.40 of 20 g (7.60 g to go)``; "" before any."""
    if not goal or not state:
        return ""
    if goal.get("task") == "pour":
        target = float(goal.get("target_mass_g") or 0.0)
        poured = sum(float(p.get("delivered_g") or 0.0) for p in state.get("pours") or [])
        tol = float(goal.get("mass_tolerance_g", 0.2))
        return f"{poured:.2f} of {_num(target)} g" + (" (within tolerance)" if abs(target - poured) <= tol else f" ({max(target - poured, 0.0):.2f} g to go)")
    readings = [r for r in state.get("readings") or [] if r.get("ph") is not None]
    if not readings:
        return "not measured yet"
    last, adds = readings[-1], len(state.get("additions") or [])
    stale = " (before the last addition)" if int(last.get("after_additions") or 0) < adds else ""
    parts = [_distance("pH", float(last["ph"]), goal.get("target_ph"), goal.get("ph_tolerance", 0.2), 2)]
    if goal.get("task") == "phec" and last.get("ec_us_cm") is not None:
        parts.append(_distance("EC", float(last["ec_us_cm"]), goal.get("target_ec_us_cm"), goal.get("ec_tolerance_us_cm", 30.0), 0))
    return ", ".join(p for p in parts if p) + stale


def _distance(name: str, value: float, target: Any, tolerance: Any, places: int) -> str:
    if target is None:
        return f"{name} {value:.{places}f}"
    gap = abs(value - float(target))
    if gap <= float(tolerance or 0.0):
        return f"{name} {value:.{places}f} (within tolerance)"
    return f"{name} {value:.{places}f} -> {float(target):.{places}f} ({gap:.{places}f} to go)"


def record_label(record: str | None, recording: str | None = None) -> str:
    """The recording in the status bar: the trial's file once known, else the folder (``~`` for
    the home folder), or ``off``."""
    from pathlib import Path, PurePath

    if recording:
        return PurePath(recording).name
    if not record:
        return "off"
    home = str(Path.home())
    return "~" + record[len(home):] if record.startswith(home + "/") else record


def memory_label(memory: str | None) -> str:
    """The bank in the status bar: its file name, or ``off`` (no --memory: nothing retrieved or kept)."""
    if not memory:
        return "off"
    from pathlib import PurePath

    return PurePath(memory).name
