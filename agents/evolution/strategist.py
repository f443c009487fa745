"""Strategist.extract: turn a finished trajectory into skill, strategy and safety experience.

The outer loop's first step. From what the trial *measured* (readings, the balance's record of
each addition, gate blocks, human vetoes) it writes three kinds of record, each with the state
condition it held under, a payload the planner uses directly and a short text:

- **skill**: the effective strength ``k`` of each reagent in this lab (true / label
  concentration, dispenser bias and all), fitted by replaying the trial's doses through the
  agent's own PHREEQC sample model; with the error the first dose reached and, when that dose
  missed because it trusted an older strength, the strength it replaced (``_replaces_k``: how the
  planner tells fresh from stale after a new bottle).
- **strategy**: a dose–response pair from this starting state: initial pH/EC -> the single dose
  of the main reagent that reaches the target, with what the trial actually did beside it.
- **safety**: a precondition rule for every distinct gate block (``before`` an action,
  ``check`` something, ``remedy`` action) and one for every human veto, with its reason.

Payload keys that start with ``_`` are informational: the bank stores and merges them but never
compares them (``memory.similarity.compared``), so two trials that found the same strength agree
even though their residual errors differ. ``_rtol`` tells the bank how precise the estimate is.

The deterministic extractor is the default. ``LLMStrategist`` (``llm_strategist``) rewrites
the texts through an OpenAI-compatible chat endpoint and falls back to the deterministic texts
on any error; payloads always come from the deterministic fit (``titration_fit``), because the
planner computes with them. The Strategist in use is passed to the trial runner (``OuterLoop``).
"""

from __future__ import annotations

import re
import time
from typing import Any

from agents.evolution.titration_fit import (
    ACID_BASE,
    DEFAULT_LABELS,
    DOSE_CLAMP_G,
    Titration,
    first_dose,
    first_pour_loss_g,
    pour_loss_g,
    replay_titration,
    strength_rtol,
)
from agents.evolution.recoveries import condition_facts, grip_that_held, recovery_after, scope
from agents.goals import Goal
from agents.loop.trajectory import Block, Trajectory
from agents.safety.sanitize import action_name, block_summary, summary
from memory import Experience

#: A counter-reagent (base after an acid overshoot) is remembered only if it moved the pH this far.
MIN_COUNTER_MOVE_PH = 1.0

#: Gate codes -> the precondition a planner can check before the action (and the remedy).
PRECONDITIONS: dict[str, dict[str, str]] = {
    "phys.unlocated": {"before": "grasp", "check": "located", "remedy": "observe"},
    "grasp.missed": {"before": "grasp", "check": "located", "remedy": "observe"},
    "proc.hands_full": {"before": "grasp", "check": "gripper_empty", "remedy": "place"},
    "proc.probe_dirty": {"before": "measure", "check": "probe_clean", "remedy": "rinse"},
    "proc.unstirred": {"before": "measure", "check": "stirred", "remedy": "stir"},
    "phys.overflow": {"before": "pour", "check": "dose_limit", "remedy": "smaller_dose"},
    "phys.pour_more_than_held": {"before": "pour", "check": "dose_limit", "remedy": "smaller_dose"},
    "phys.reagent_left": {"before": "dispense", "check": "dose_limit", "remedy": "smaller_dose"},
    "phys.balance_capacity": {"before": "pour", "check": "dose_limit", "remedy": "smaller_dose"},
}


# --------------------------------------------------------------------------- the extractor


class Strategist:
    """The deterministic extractor. Subclasses may rewrite texts (``LLMStrategist``)."""

    name = "deterministic"

    def extract(self, trajectory: Trajectory, goal: Goal, lab_id: str) -> list[Experience]:
        """Experience from one trial: its final state's readings and additions, its gate
        blocks and vetoes, and its dispatched actions (pour gains come from these, and which
        experience each dose used)."""
        out: list[Experience] = []
        if goal.task in ("ph", "phec"):
            out += self._titration(trajectory, goal, lab_id)
        elif goal.task == "pour":
            out += self._pour(trajectory, goal, lab_id)
        out += self._safety(trajectory, goal, lab_id)
        return out

    # ------------------------------------------------------------------ ph / phec

    def _titration(self, traj: Trajectory, goal: Goal, lab_id: str) -> list[Experience]:
        labels = {**DEFAULT_LABELS, **{k: float(v) for k, v in traj.labels.items() if v}}
        t = replay_titration(traj.state, goal, labels)
        if t is None:
            return []
        trial_id, last_step = traj.trial_id, traj.steps
        ph0 = float(t.first.ph)
        base = {"task": goal.task, "lab_id": lab_id, "liquid": "sample"}
        out: list[Experience] = []
        first = first_dose(t, goal)
        main = "HCl" if goal.target_ph is not None and ph0 > goal.target_ph else "NaOH"
        for reagent in sorted(r for r, ok in t.informative.items() if ok):
            if reagent in ACID_BASE and reagent != main and t.moved(reagent) < MIN_COUNTER_MOVE_PH:
                # A small back-titration: its strength is fitted on top of the main reagent's
                # (confounded with it) from a short move. Not worth remembering.
                continue
            payload = self._strength_payload(t, reagent, labels, traj, goal, first if first and first["reagent"] == reagent else None)
            label = payload["label_molar"]
            text = f"In {lab_id}, {reagent} acts as {t.model.k[reagent] * label:.4f} M ({t.model.k[reagent]:.3f} x its {label:g} M label)"
            if "_replaces_k" in payload:
                text += f", not {payload['_replaces_k']:.3f} x as its first dose assumed (a new bottle?)"
            if "_first_dose_error_ph" in payload:
                text += f"; the first dose ended {payload['_first_dose_error_ph']:+.2f} pH from target"
            out.append(Experience(kind="skill", task=goal.task, condition={**base, "reagent": reagent}, payload=payload,
                                  text=text + ".", trial_id=trial_id, step_first=0, step_last=last_step, goal_text=goal.text()))
        strategy = self._strategy(t, goal, base, labels)
        if strategy is not None:
            strategy.trial_id, strategy.step_first, strategy.step_last = trial_id, 0, last_step
            out.append(strategy)
        return out

    def _strength_payload(self, t: Titration, reagent: str, labels: dict[str, float], traj: Trajectory, goal: Goal,
                          first: dict[str, Any] | None) -> dict[str, Any]:
        """A skill record's payload: the fitted strength, how precise it is, and, when the first
        dose trusted a remembered strength and missed, the strength it replaces."""
        k = t.model.k[reagent]
        payload: dict[str, Any] = {
            "reagent": reagent,
            "k": round(k, 4),
            "label_molar": labels.get(reagent, 0.1),
            "_rtol": strength_rtol(t.moved(reagent)) if reagent in ACID_BASE else 0.1,
            "_doses": sum(1 for a in t.additions if a.reagent == reagent),
            "_residual_ph": t.residual_ph,
            "_pour_loss_g": pour_loss_g(t.additions, reagent),
        }
        dry = first_pour_loss_g(t.additions, reagent)
        if dry is not None:
            payload["_first_pour_loss_g"] = dry
        if first is None:
            return payload
        payload["_first_dose_error_ph"] = first["error_ph"]
        # Which experience the dose used travels with the action that delivered it.
        trusted = bool(traj.used_for_addition(first["index"]))
        replaced = first.get("assumed_k") if trusted else None
        if replaced is not None and abs(first["error_ph"]) > goal.ph_tolerance and abs(replaced - k) / k > payload["_rtol"]:
            payload["_replaces_k"] = round(replaced, 4)
            # When it was noted (Unix s), like the date in a lab notebook: a bottle can come
            # back to an old strength, and then the later of two claims is the truth.
            payload["_noted_at"] = round(time.time(), 3)
        return payload

    def _strategy(self, t: Titration, goal: Goal, base: dict[str, Any], labels: dict[str, float]) -> Experience | None:
        ph0 = float(t.first.ph)
        ec0 = t.first.ec_us_cm
        reagent = "HCl" if ph0 > goal.target_ph else "NaOH"
        if not t.informative.get(reagent):
            return None
        model = t.model
        dose = model.dose_for(reagent, goal.target_ph, {}, labels)
        if not DOSE_CLAMP_G[0] <= dose < 12.0:
            return None
        total = {r: round(g, 4) for r, g in t.doses().items()}
        final = t.final
        payload: dict[str, Any] = {
            "reagent": reagent,
            "dose_g": round(dose, 4),
            "_rtol": strength_rtol(t.moved(reagent)),
            "_initial_ph": ph0,
            "_initial_ec_us_cm": ec0,
            "_total_g": total,
            "_additions": len(t.additions),
            "_final_ph": None if final is None else float(final.ph),
        }
        cond = {**base, "reagent": reagent, "initial_ph": round(ph0, 2), "target_ph": goal.target_ph}
        if ec0 is not None:
            cond["initial_ec_us_cm"] = round(float(ec0), 1)
        if goal.task == "phec" and goal.target_ec_us_cm is not None and "KCl" in labels and t.informative.get("KCl"):
            kcl = model.dose_for_ec("KCl", goal.target_ec_us_cm, {reagent: dose}, labels)
            payload["kcl_g"] = round(kcl, 4)
            cond["target_ec_us_cm"] = goal.target_ec_us_cm
        did = ", ".join(f"{g:.3f} g {r}" for r, g in total.items())
        end = "" if final is None else f", ended at pH {float(final.ph):.2f}"
        ec_text = "" if ec0 is None else f", EC {float(ec0):.0f} uS/cm"
        text = (f"From pH {ph0:.2f}{ec_text} to pH {goal.target_ph:.2f}: about {dose:.3f} g {reagent} in one addition, "
                f"then re-measure (this trial: {len(t.additions)} additions, {did}{end}).")
        return Experience(kind="strategy", task=goal.task, condition=cond, payload=payload, text=text, goal_text=goal.text())

    # ------------------------------------------------------------------ pour

    def _pour(self, traj: Trajectory, goal: Goal, lab_id: str) -> list[Experience]:
        """The trial's first pour: its gains and the error, time and flow it measured.

        Only the first: it is the one the planner chose gains for; a top-up is a small
        correction with gentler gains, not a way to pour this liquid to this mass. ``_rtol``
        is small, so another gain set is another record (two gain sets are not averaged into
        one nobody poured with) and the same gain set confirms its record.
        """
        out = []
        for a in traj.actions:
            act, fb = a.action, a.feedback
            if act.get("action") != "pour" or not a.ok:
                continue
            args = act.get("args", {})
            delivered = fb.get("delivered_g", fb.get("poured_g"))
            if delivered is None:
                continue
            err = float(delivered) - float(args.get("mass_g", 0.0))
            settled, after = traj.state.O.balance_g, fb.get("balance_g")
            if sum(1 for b in traj.actions if b.ok and b.action.get("action") == "pour") == 1 and settled is not None and isinstance(after, (int, float)):
                # The only pour: what the balance read once it settled at the end of the trial
                # (drops still falling, the filter's lag) belongs to its error too.
                err += float(settled) - float(after)
            gains = {g: float(args[g]) for g in ("kp", "kd", "pre_stop_g", "approach_tilt_rad", "drain_s") if g in args}
            payload = {"gains": gains, "_error_g": round(err, 3), "_rtol": 0.02, "_mass_g": float(args.get("mass_g", 0.0))}
            # What the pour measured of the flow (the balance): how long it took, the tilt at
            # which liquid first arrived, the peak flow, what arrived after the stop and what
            # dripped in during the drain hold.
            for key, fb_key in (("_pour_s", "pour_s"), ("_onset_tilt_rad", "onset_tilt_rad"), ("_flow_peak_g_s", "flow_peak_g_s"), ("_overrun_g", "overrun_g"),
                                ("_drip_g", "drip_g"), ("_flow_gain_g_s_rad", "flow_gain_g_s_rad"), ("_stop_flow_g_s", "stop_flow_g_s")):
                if isinstance(fb.get(fb_key), (int, float)):
                    payload[key] = round(float(fb[fb_key]), 3)
            # The outcome is part of the condition: an accurate pour and one that missed are
            # different facts (a base to build on, a ceiling not to explore past), so a later
            # pour with other gains does not merge with or vote down the other kind.
            cond = {"task": goal.task, "lab_id": lab_id, "liquid": goal.liquid, "target_g": goal.target_mass_g, "outcome": pour_outcome(err, goal.mass_tolerance_g)}
            took = f" in {payload['_pour_s']:.1f} s" if "_pour_s" in payload else ""
            text = f"Pouring {goal.liquid} to {goal.target_mass_g:g} g with " + ", ".join(f"{k} {v:g}" for k, v in gains.items()) + f" ended {err:+.2f} g off{took}."
            out.append(Experience(kind="skill", task=goal.task, condition=cond, payload=payload, text=text,
                                  trial_id=traj.trial_id, step_first=a.step, step_last=a.step, goal_text=goal.text()))
            break
        return out

    # ------------------------------------------------------------------ safety

    def _safety(self, traj: Trajectory, goal: Goal, lab_id: str) -> list[Experience]:
        out: list[Experience] = []
        seen: dict[tuple[str, str], Experience] = {}
        for block in traj.blocks:
            # A code and a short sanitised summary, never a reply's raw text (issue 14).
            code, act = summary(block.code or "unknown", 40), action_name(block.action)
            key = (code, act)
            step = block.step
            if key in seen:
                rec = seen[key]
                rec.payload["_count"] += 1
                rec.step_last = step
                continue
            rec = self._block_record(traj, block, code, act, goal, lab_id)
            seen[key] = rec
            out.append(rec)
        out += [self._veto_record(traj, veto, goal, lab_id) for veto in traj.vetoes]
        out += [self._grip_record(traj, obj, rec, goal) for obj, rec in grip_that_held(traj).items()]
        return out

    def _grip_record(self, traj: Trajectory, obj: str, rec: dict[str, Any], goal: Goal) -> Experience:
        """A hold that let go as a safety record of physics: the object, the grip it slipped at
        and the grip that then held it (the way round: grip harder), for any lab's next grasp."""
        worked = rec["held_at_n"] is not None
        payload = {"code": rec["code"], "layer": "lab", "action": "grasp", "object": obj, "grip_force_n": rec["held_at_n"], "_slipped_at_n": rec["slipped_at_n"],
                   "rule": {"before": "grasp", "check": "grip_needed", "remedy": "grip harder"}, "recovery": {"name": "grip_harder", "worked": worked}, "_count": rec["count"]}
        cond = {"task": goal.task, "action": "grasp", "code": rec["code"], "scope": "physics", "object": obj}
        held = f" it held at {rec['held_at_n']:g} N." if worked else " nothing held it."
        text = f"{obj} slipped from a {rec['slipped_at_n'] or 0:g} N grip ({rec['code']}, {rec['count']}x);{held}"
        return Experience(kind="safety", task=goal.task, condition=cond, payload=payload, text=text, trial_id=traj.trial_id,
                          step_first=rec["step"], step_last=rec["step"], goal_text=goal.text())

    def _veto_record(self, traj: Trajectory, veto: Any, goal: Goal, lab_id: str) -> Experience:
        """A person's veto as a safety record of their lab: what was refused (the action, its
        reagent and amount), their reason, and what they accepted instead (``limit_g``)."""
        act, reason = str(veto.action or ""), (veto.reason or "no reason given").strip()
        what = veto.args.get("reagent") or veto.args.get("target")
        rule: dict[str, Any] = {"before": act, "check": "human_veto", "remedy": "propose something else"}
        refused = veto.args.get("mass_g")
        accepted = next((a for a in traj.actions if a.step > veto.step and a.ok and a.action.get("action") == act
                         and (a.action.get("args") or {}).get("reagent", (a.action.get("args") or {}).get("target")) == what), None)
        amount = (accepted.action.get("args") or {}).get("mass_g") if accepted is not None else None
        if isinstance(refused, (int, float)) and isinstance(amount, (int, float)) and amount < refused:
            rule["limit_g"] = round(float(amount), 4)
        way = recovery_after(traj, Block(veto.step, act, "human.veto"))
        payload = {"code": "human.veto", "action": act, "rule": rule, "recovery": {"name": way["name"], "worked": bool(way["worked"])},
                   "_reason": reason, "_by": veto.by, "_refused": {k: v for k, v in veto.args.items() if k in ("reagent", "target", "mass_g")}}
        # The reason is part of the condition: two different objections are two rules.
        cond = {"task": goal.task, "lab_id": lab_id, "action": act, "code": "human.veto", "scope": "lab", "reason": _norm(reason)}
        if what is not None:
            cond["what"] = str(what)[:40]
        limit = f"; accepted {rule['limit_g']:g} g instead" if "limit_g" in rule else ""
        return Experience(kind="safety", task=goal.task, condition=cond, payload=payload, text=f"A person vetoed {act}: {reason}{limit}",
                          trial_id=traj.trial_id, step_first=veto.step, step_last=veto.step, goal_text=goal.text())


    def _block_record(self, traj: Trajectory, block: Any, code: str, act: str, goal: Goal, lab_id: str) -> Experience:
        """One block's safety record: the rule (before, check, remedy), the blocked proposal and
        the way round it that worked (or that none did), under the facts it holds for: physics
        (the bench facts, any lab) or this lab's (its id)."""
        rule = {**PRECONDITIONS.get(code, {"before": act, "check": code, "remedy": "replan"})}
        limit = _limit_g(block.remedy)
        if limit is not None:
            rule["limit_g"] = limit
        way = recovery_after(traj, block)
        recovery = {"name": way["name"], "worked": bool(way["worked"])}
        payload = {"code": code, "layer": block.layer, "action": act, "rule": rule, "recovery": recovery, "_count": 1,
                   "_field": block.field, "_remedy": block.remedy, "_tried": way["tried"], "_steps": way["steps"]}
        where = scope(code)
        condition: dict[str, Any] = {"task": goal.task, "action": act, "code": code, "scope": where, **condition_facts(code, traj.bench)}
        if where == "lab":
            condition["lab_id"] = lab_id
        found = (f" Way round it: {way['name']} (worked)." if way["worked"] else
                 f" Tried {', '.join(way['tried'])}: none worked." if way["tried"] else " No way round it was found.")
        text = (f"Before {rule['before']}: check {rule['check']} (the gate blocked {act}: {block_summary(block.layer, code, block.message)}). "
                f"Remedy: {summary(block.remedy, 160)}.{found}")
        return Experience(kind="safety", task=goal.task, condition=condition, payload=payload, text=text, trial_id=traj.trial_id,
                          step_first=block.step, step_last=block.step, goal_text=goal.text())


def pour_outcome(error_g: float, tolerance_g: float) -> str:
    """``accurate`` (within a quarter of the tolerance), ``near`` (within half) or ``missed``."""
    if abs(error_g) <= tolerance_g / 4:
        return "accurate"
    return "near" if abs(error_g) <= tolerance_g / 2 else "missed"


def _limit_g(remedy: str) -> float | None:
    m = re.search(r"at most\s+([0-9.]+)\s*g", remedy or "")
    return float(m.group(1)) if m else None


def _norm(text: str) -> str:
    return " ".join(text.lower().split())[:80]
