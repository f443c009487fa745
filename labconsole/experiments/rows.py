"""One row per trial, from the trial's own result: what every harness tabulates.

``trial_row`` reads only what the agent recorded (``TrialResult`` and its trajectory): no
event stream is replayed and no simulator truth is read here. A harness adds its own columns
beside it (the trial number of a stream, the bank's size, the simulator's truth for a figure).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from agents.loop.trial import TrialResult
    from agents.loop.trajectory import Trajectory

#: Reagents whose first dose is the one whose error a learning curve follows (a pH+EC trial may
#: add salt first, which moves no pH).
ACID_BASE = ("HCl", "NaOH")


def trial_row(result: TrialResult) -> dict[str, Any]:
    """The trial's row: its summary, and what its trajectory says (pours, readings, blocks, the
    first dose's error, the experience retrieved, used and extracted)."""
    tau = result.trajectory
    if tau is None:
        raise ValueError(f"trial {result.trial_id} carries no trajectory (a TrialResult from TrialRunner.run carries one)")
    goal = tau.goal
    pour_actions = [a for a in tau.actions if a.action.get("action") == "pour"]
    return {
        "trial_id": result.trial_id, "task": result.task, "method": result.method, "policy": result.policy, "seed": result.seed,
        "goal": goal.to_dict() if goal is not None else {}, "success": result.success, "additions": result.additions,
        "gate_intercepts": result.gate_intercepts, "blocks": [str(b.code) for b in tau.blocks], "vetoes": result.vetoes, "steps": result.steps,
        "lab_time_s": result.lab_time_s, "wall_time_s": result.wall_time_s, "final": result.final, "report": result.report,
        # Every pour the agent tried, by its own record (also those the balance saw deliver nothing).
        "pours": len(tau.state.pours),
        "pour_actions": len(pour_actions), "pour_s": round(sum(float(a.feedback.get("pour_s") or 0.0) for a in pour_actions), 2),
        "readings": measured(tau), "initial_ph": initial_ph(tau), "first_dose_error_ph": first_dose_error(tau),
        "retrieved": len(tau.retrieved), "used": len(tau.used), "extracted": len(result.learned.experience),
        "memory_changes": result.memory_changes, "stale_noted": stale_noted(tau),
        # What the trial's model requests cost (None for the planner): tokens, latency, parse failures.
        "llm": result.llm,
        # Help asked for (done or cannot), and the ways round blocks the trial took, in order.
        "assistance_requests": result.assistance_requests, "assistance": [f"{a['request'].get('request')} {a['request'].get('target')}: {a['answer']}" for a in tau.assistance],
        "recoveries": recoveries(tau),
    }


def recoveries(tau: Trajectory) -> list[str]:
    """The ways round a block the trial took (``code: way``), in the order first taken."""
    return list(dict.fromkeys(f"{a.recovery['for']}: {a.recovery['name']}" for a in tau.actions if a.recovery))


def measured(tau: Trajectory) -> list[dict[str, Any]]:
    """The trial's measurements as the meter gave them: lab time, pH, EC."""
    return [{"t_lab": a.t_lab, "ph": a.feedback.get("ph"), "ec_us_cm": a.feedback.get("ec_us_cm")} for a in tau.actions
            if a.action.get("action") == "measure" and (a.feedback.get("ph") is not None or a.feedback.get("ec_us_cm") is not None)]


def initial_ph(tau: Trajectory) -> float | None:
    readings = tau.state.readings
    return float(readings[0].ph) if readings and readings[0].ph is not None else None


def first_dose_error(tau: Trajectory) -> float | None:
    """The pH the first acid or base dose reached, minus the target (None without a reading after it)."""
    goal = tau.goal
    if goal is None or goal.target_ph is None:
        return None
    i = next((n for n, a in enumerate(tau.state.additions) if a.reagent in ACID_BASE), None)
    if i is None:
        return None
    after = next((r for r in tau.state.readings if r.after_additions == i + 1 and r.ph is not None), None)
    return round(float(after.ph) - goal.target_ph, 3) if after is not None else None


def stale_noted(tau: Trajectory) -> bool:
    """Whether the Operator noted that remembered experience looked stale (a new bottle)."""
    return any(a.action.get("action") == "note" and "stale" in a.intent for a in tau.actions)
