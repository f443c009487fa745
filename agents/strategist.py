"""Strategist.extract: turn a finished trajectory into skill, strategy and safety experience.

Deterministic by default. Each record carries the condition it held under (task, lab, reagent,
initial pH/EC, target), a payload the planner can use directly, and a short text for people and
LLMs. The experience records are the memory package's own type.
"""

from __future__ import annotations

from typing import Any

from agents.goals import Goal
from agents.tools.dose import SampleModel
from memory import Experience


def extract(trajectory: dict[str, Any], goal: Goal, lab_id: str) -> list[Experience]:
    """Experience from one trial.

    ``trajectory`` holds ``trial_id``, ``state`` (final LabState dict), ``blocks`` (gate
    verdicts with step), ``vetoes`` (human vetoes with reason and step), ``success`` and
    ``steps`` (number of steps).
    """
    out: list[Experience] = []
    trial_id = trajectory["trial_id"]
    state = trajectory["state"]
    last_step = int(trajectory.get("steps", 0))
    readings = [r for r in state.get("readings", []) if r.get("ph") is not None]
    additions = state.get("additions", [])
    base = {"task": goal.task, "lab_id": lab_id}
    if goal.task in ("ph", "phec") and readings and additions:
        labels = {"HCl": 0.1, "NaOH": 0.1, "KCl": 1.0}
        labels.update(trajectory.get("labels", {}))
        model = SampleModel(water_g=goal.sample_ml)
        model.fit_buffer(float(readings[0]["ph"]), float(readings[0].get("ec_us_cm") or 100.0))
        # Effective strength of each acid/base from the last reading that followed it.
        for reagent in sorted({a["reagent"] for a in additions} & {"HCl", "NaOH"}):
            doses: dict[str, float] = {}
            for a in additions:
                doses[a["reagent"]] = doses.get(a["reagent"], 0.0) + float(a["mass_g"])
            final = readings[-1]
            if final.get("after_additions") != len(additions):
                continue
            k = model.fit_strength(reagent, doses, float(final["ph"]), labels)
            if not 0.3 < k < 3.0:
                continue  # a fit at the bound says the model does not explain this trial
            out.append(
                Experience(
                    kind="skill",
                    task=goal.task,
                    condition={**base, "reagent": reagent},
                    payload={"reagent": reagent, "k": round(k, 4), "label_molar": labels.get(reagent), "n": 1},
                    text=f"In {lab_id}, {reagent} acts as {k * labels.get(reagent, 0.1):.4f} M (k = {k:.3f} of its label).",
                    trial_id=trial_id,
                    step_first=0,
                    step_last=last_step,
                    goal_text=goal.text(),
                )
            )
        total = {}
        for a in additions:
            total[a["reagent"]] = total.get(a["reagent"], 0.0) + float(a["mass_g"])
        first_ph = float(readings[0]["ph"])
        out.append(
            Experience(
                kind="strategy",
                task=goal.task,
                condition={**base, "initial_ph": round(first_ph, 2), "target_ph": goal.target_ph, "reagent": max(total, key=total.get)},
                payload={"initial_ph": first_ph, "initial_ec_us_cm": readings[0].get("ec_us_cm"), "target_ph": goal.target_ph, "total_g": {r: round(g, 4) for r, g in total.items()}, "additions": len(additions), "success": bool(trajectory.get("success"))},
                text=f"From pH {first_ph:.2f}, {', '.join(f'{g:.3f} g {r}' for r, g in total.items())} in {len(additions)} additions reached pH {readings[-1]['ph']:.2f} (target {goal.target_ph:.2f}).",
                trial_id=trial_id,
                step_first=0,
                step_last=last_step,
                goal_text=goal.text(),
            )
        )
    for block in trajectory.get("blocks", []):
        out.append(
            Experience(
                kind="safety",
                task=goal.task,
                condition={**base, "action": block.get("action", "")},
                payload={"code": block.get("code"), "layer": block.get("layer"), "action": block.get("action"), "remedy": block.get("remedy")},
                text=f"Gate blocked {block.get('action')}: {block.get('message')} Remedy: {block.get('remedy')}",
                trial_id=trial_id,
                step_first=int(block.get("step", 0)),
                step_last=int(block.get("step", 0)),
                goal_text=goal.text(),
            )
        )
    for veto in trajectory.get("vetoes", []):
        out.append(
            Experience(
                kind="safety",
                task=goal.task,
                condition={**base, "action": veto.get("action", "")},
                payload={"code": "human.veto", "action": veto.get("action"), "reason": veto.get("reason")},
                text=f"A person vetoed {veto.get('action')}: {veto.get('reason') or 'no reason given'}",
                trial_id=trial_id,
                step_first=int(veto.get("step", 0)),
                step_last=int(veto.get("step", 0)),
                goal_text=goal.text(),
            )
        )
    return out
