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

The deterministic extractor is the default. ``LLMStrategist`` rewrites the texts through an
OpenAI-compatible chat endpoint (the LLM policy's ``ChatClient``) and falls back to the
deterministic texts on any error; payloads always come from the deterministic fit, because the
planner computes with them.
"""

from __future__ import annotations

import contextlib
import json
import logging
import re
import time
from dataclasses import dataclass, field
from typing import Any, Iterator

from agents.goals import Goal
from agents.chemistry_model import SampleModel
from memory import Experience

log = logging.getLogger(__name__)

DEFAULT_LABELS = {"HCl": 0.1, "NaOH": 0.1, "KCl": 1.0}
ACID_BASE = ("HCl", "NaOH")
#: Bounds of the strength fit (agents.chemistry_model.SampleModel.fit_strength); a fit at a bound
#: says the model does not explain the trial.
K_BOUNDS = (0.2, 5.0)
#: The planner's dose clamps (agents.policies.planner); a clamped first dose says nothing
#: about the strength it assumed.
DOSE_CLAMP_G = (0.01, 10.0)
#: Below this much delivered reagent, or this much pH movement, a dose carries no information.
MIN_INFORMATIVE_G = 0.02
MIN_INFORMATIVE_PH = 0.08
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


# --------------------------------------------------------------------------- facts of a trial


@dataclass
class Titration:
    """What a pH/EC trajectory measured, and the sample model refitted from it."""

    readings: list[dict[str, Any]]
    additions: list[dict[str, Any]]
    labels: dict[str, float]
    model: SampleModel
    informative: dict[str, bool] = field(default_factory=dict)
    residual_ph: float | None = None

    @property
    def first(self) -> dict[str, Any]:
        return self.readings[0]

    @property
    def final(self) -> dict[str, Any] | None:
        last = self.readings[-1]
        return last if last.get("after_additions") == len(self.additions) else None

    def doses(self, n: int | None = None) -> dict[str, float]:
        out: dict[str, float] = {}
        for a in self.additions[: len(self.additions) if n is None else n]:
            out[a["reagent"]] = out.get(a["reagent"], 0.0) + float(a["mass_g"])
        return out


def replay_titration(state: dict[str, Any], goal: Goal, labels: dict[str, float]) -> Titration | None:
    """Refit the planner's sample model to a trial's readings, in the order it took them.

    The buffer comes from the first reading; after each addition, the strength of the reagent
    just added is fitted to the reading that followed (EC for KCl), as the planner does online.
    Returns None when there is nothing to fit (no reading, or no addition).
    """
    readings = [r for r in state.get("readings", []) if r.get("ph") is not None]
    additions = [a for a in state.get("additions", []) if a.get("reagent") in (*ACID_BASE, "KCl")]
    if not readings or not additions or readings[0].get("after_additions", 0) != 0:
        return None
    model = SampleModel(water_g=goal.sample_ml)
    model.fit_buffer(float(readings[0]["ph"]), float(readings[0].get("ec_us_cm") or 100.0))
    t = Titration(readings, additions, labels, model)
    moved: dict[str, float] = {}
    delivered: dict[str, float] = {}
    prev = readings[0]
    for r in readings[1:]:
        n = int(r.get("after_additions", 0))
        if n == 0 or n == prev.get("after_additions"):
            prev = r
            continue
        last = additions[n - 1]["reagent"]
        doses = t.doses(n)
        if last in ACID_BASE:
            model.fit_strength(last, doses, float(r["ph"]), labels)
            moved[last] = moved.get(last, 0.0) + abs(float(r["ph"]) - float(prev["ph"]))
        elif last == "KCl" and r.get("ec_us_cm") is not None:
            model.fit_ec_strength("KCl", doses, float(r["ec_us_cm"]), labels)
            moved["KCl"] = moved.get("KCl", 0.0) + 1.0
        prev = r
    for a in additions:
        delivered[a["reagent"]] = delivered.get(a["reagent"], 0.0) + float(a["mass_g"])
    for reagent, grams in delivered.items():
        k = model.k.get(reagent, 1.0)
        t.informative[reagent] = (
            grams >= MIN_INFORMATIVE_G
            and moved.get(reagent, 0.0) >= MIN_INFORMATIVE_PH
            and K_BOUNDS[0] * 1.05 < k < K_BOUNDS[1] * 0.95
        )
    # How well the final strengths explain every reading (pH units).
    errs = []
    for r in readings[1:]:
        n = int(r.get("after_additions", 0))
        if n:
            errs.append(abs(model.predict_ph(t.doses(n), labels) - float(r["ph"])))
    t.residual_ph = round(max(errs), 3) if errs else None
    return t


def strength_rtol(ph_moved: float) -> float:
    """How precisely a strength is known from a dose that moved the pH by ``ph_moved``.

    A reading is good to ~0.02 pH, so a 2-unit move pins k to a few per cent and a 0.2-unit move
    to ~25 %; the floor of 8 % is the model's own reproducibility (its buffer is a guess fitted to
    one reading: a base's strength fitted from different samples varies by ~3-5 %). The bank
    treats two strengths further apart than this as a contradiction.
    """
    return round(min(0.25, max(0.08, 0.04 + 0.04 / max(ph_moved, 0.1))), 3)


# --------------------------------------------------------------------------- the extractor


class Strategist:
    """The deterministic extractor. Subclasses may rewrite texts (``LLMStrategist``)."""

    name = "deterministic"

    def extract(self, trajectory: dict[str, Any], goal: Goal, lab_id: str) -> list[Experience]:
        """Experience from one trial.

        ``trajectory`` holds ``trial_id``, ``state`` (the final LabState as a dict), ``blocks``
        (gate verdicts with ``action`` and ``step``), ``vetoes`` (``action``, ``reason``,
        ``step``), ``success``, ``steps`` and ``labels`` (reagent -> label mol/L); optionally
        ``actions`` (dispatched actions with their feedback; pour gains come from these).
        """
        out: list[Experience] = []
        if goal.task in ("ph", "phec"):
            out += self._titration(trajectory, goal, lab_id)
        elif goal.task == "pour":
            out += self._pour(trajectory, goal, lab_id)
        out += self._safety(trajectory, goal, lab_id)
        return out

    # ------------------------------------------------------------------ ph / phec

    def _titration(self, traj: dict[str, Any], goal: Goal, lab_id: str) -> list[Experience]:
        labels = {**DEFAULT_LABELS, **{k: float(v) for k, v in (traj.get("labels") or {}).items() if v}}
        t = replay_titration(traj["state"], goal, labels)
        if t is None:
            return []
        trial_id, last_step = traj["trial_id"], int(traj.get("steps", 0))
        ph0 = float(t.first["ph"])
        ec0 = t.first.get("ec_us_cm")
        base = {"task": goal.task, "lab_id": lab_id, "liquid": "sample"}
        out: list[Experience] = []
        first_dose = self._first_dose(t, goal)
        main = "HCl" if goal.target_ph is not None and ph0 > goal.target_ph else "NaOH"
        for reagent in sorted(r for r, ok in t.informative.items() if ok):
            if reagent in ACID_BASE and reagent != main and self._moved(t, reagent) < MIN_COUNTER_MOVE_PH:
                # A small back-titration: its strength is fitted on top of the main reagent's
                # (confounded with it) from a short move. Not worth remembering.
                continue
            k = t.model.k[reagent]
            label = labels.get(reagent, 0.1)
            moved = self._moved(t, reagent)
            payload: dict[str, Any] = {
                "reagent": reagent,
                "k": round(k, 4),
                "label_molar": label,
                "_rtol": strength_rtol(moved) if reagent in ACID_BASE else 0.1,
                "_doses": sum(1 for a in t.additions if a["reagent"] == reagent),
                "_residual_ph": t.residual_ph,
                "_pour_loss_g": _pour_loss_g(t.additions, reagent),
            }
            if first_dose and first_dose["reagent"] == reagent:
                payload["_first_dose_error_ph"] = first_dose["error_ph"]
                replaced = first_dose.get("assumed_k") if _trusted_experience(traj, first_dose) else None
                if replaced is not None and abs(first_dose["error_ph"]) > goal.ph_tolerance and abs(replaced - k) / k > payload["_rtol"]:
                    payload["_replaces_k"] = round(replaced, 4)
                    # When it was noted (Unix s), like the date in a lab notebook: a bottle can
                    # come back to an old strength, and then the later of two claims is the truth.
                    payload["_noted_at"] = round(time.time(), 3)
            text = f"In {lab_id}, {reagent} acts as {k * label:.4f} M ({k:.3f} x its {label:g} M label)"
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

    @staticmethod
    def _moved(t: Titration, reagent: str) -> float:
        total, prev = 0.0, t.readings[0]
        for r in t.readings[1:]:
            n = int(r.get("after_additions", 0))
            if n and n != prev.get("after_additions") and t.additions[n - 1]["reagent"] == reagent:
                total += abs(float(r["ph"]) - float(prev["ph"]))
            prev = r
        return total

    @staticmethod
    def _first_dose(t: Titration, goal: Goal) -> dict[str, Any] | None:
        """The first addition, the error its reading showed, and the strength it assumed.

        The planner doses to the target with its current strength estimate, so the requested
        mass says which strength it believed (unless the dose was clamped).
        """
        # The first acid or base dose (a pH+EC trial may add salt first).
        i = next((n for n, a in enumerate(t.additions) if a["reagent"] in ACID_BASE), None)
        if i is None or goal.target_ph is None:
            return None
        first = t.additions[i]
        after = next((r for r in t.readings if r.get("after_additions") == i + 1), None)
        if after is None:
            return None
        before = t.doses(i)
        out: dict[str, Any] = {"reagent": first["reagent"], "error_ph": round(float(after["ph"]) - goal.target_ph, 3)}
        requested = float(first.get("requested_g") or first["mass_g"])
        if DOSE_CLAMP_G[0] < requested < DOSE_CLAMP_G[1]:
            reagent = first["reagent"]

            def implied_k(grams: float) -> float:
                probe = SampleModel(water_g=t.model.water_g, phosphate_mol=t.model.phosphate_mol, basic_fraction=t.model.basic_fraction, fitted=True)
                return probe.fit_strength(reagent, {**before, reagent: before.get(reagent, 0.0) + grams}, goal.target_ph, t.labels)

            # The request says whether the planner hedged (no strength known); what arrived says
            # which strength it believed, since a planner with experience raises its request by
            # the pour loss it expects, so that the right amount arrives.
            out["requested_k"] = implied_k(requested)
            k = implied_k(float(first["mass_g"]))
            if K_BOUNDS[0] * 1.05 < k < K_BOUNDS[1] * 0.95:
                out["assumed_k"] = k
        return out

    def _strategy(self, t: Titration, goal: Goal, base: dict[str, Any], labels: dict[str, float]) -> Experience | None:
        ph0 = float(t.first["ph"])
        ec0 = t.first.get("ec_us_cm")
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
            "_rtol": strength_rtol(self._moved(t, reagent)),
            "_initial_ph": ph0,
            "_initial_ec_us_cm": ec0,
            "_total_g": total,
            "_additions": len(t.additions),
            "_final_ph": None if final is None else float(final["ph"]),
        }
        cond = {**base, "reagent": reagent, "initial_ph": round(ph0, 2), "target_ph": goal.target_ph}
        if ec0 is not None:
            cond["initial_ec_us_cm"] = round(float(ec0), 1)
        if goal.task == "phec" and goal.target_ec_us_cm is not None and "KCl" in labels and t.informative.get("KCl"):
            kcl = model.dose_for_ec("KCl", goal.target_ec_us_cm, {reagent: dose}, labels)
            payload["kcl_g"] = round(kcl, 4)
            cond["target_ec_us_cm"] = goal.target_ec_us_cm
        did = ", ".join(f"{g:.3f} g {r}" for r, g in total.items())
        end = "" if final is None else f", ended at pH {float(final['ph']):.2f}"
        ec_text = "" if ec0 is None else f", EC {float(ec0):.0f} uS/cm"
        text = (f"From pH {ph0:.2f}{ec_text} to pH {goal.target_ph:.2f}: about {dose:.3f} g {reagent} in one addition, "
                f"then re-measure (this trial: {len(t.additions)} additions, {did}{end}).")
        return Experience(kind="strategy", task=goal.task, condition=cond, payload=payload, text=text, goal_text=goal.text())

    # ------------------------------------------------------------------ pour

    def _pour(self, traj: dict[str, Any], goal: Goal, lab_id: str) -> list[Experience]:
        """Pour gains and the error they reached, from dispatched ``pour`` actions (if given)."""
        out = []
        for a in traj.get("actions") or []:
            act, fb = a.get("action", {}), a.get("feedback", {})
            if act.get("action") != "pour" or not a.get("ok"):
                continue
            args = act.get("args", {})
            delivered = fb.get("delivered_g", fb.get("poured_g"))
            if delivered is None:
                continue
            err = float(delivered) - float(args.get("mass_g", 0.0))
            gains = {g: float(args[g]) for g in ("kp", "kd", "pre_stop_g") if g in args}
            payload = {"gains": gains, "_error_g": round(err, 3), "_rtol": 0.15}
            cond = {"task": goal.task, "lab_id": lab_id, "liquid": goal.liquid or "water", "target_g": goal.target_mass_g}
            text = f"Pouring {goal.liquid or 'water'} to {goal.target_mass_g:g} g with " + ", ".join(f"{k} {v:g}" for k, v in gains.items()) + f" ended {err:+.2f} g off."
            out.append(Experience(kind="skill", task=goal.task, condition=cond, payload=payload, text=text,
                                  trial_id=traj["trial_id"], step_first=int(a.get("step", 0)), step_last=int(a.get("step", 0)), goal_text=goal.text()))
        return out

    # ------------------------------------------------------------------ safety

    def _safety(self, traj: dict[str, Any], goal: Goal, lab_id: str) -> list[Experience]:
        out: list[Experience] = []
        seen: dict[tuple[str, str], Experience] = {}
        for block in traj.get("blocks", []):
            code, act = str(block.get("code") or "unknown"), str(block.get("action") or "")
            key = (code, act)
            step = int(block.get("step", 0))
            if key in seen:
                rec = seen[key]
                rec.payload["_count"] += 1
                rec.step_last = step
                continue
            rule = {**PRECONDITIONS.get(code, {"before": act, "check": code, "remedy": "replan"})}
            limit = _limit_g(block.get("remedy", ""))
            if limit is not None:
                rule["limit_g"] = limit
            payload = {"code": code, "layer": block.get("layer"), "action": act, "rule": rule, "_count": 1,
                       "_field": block.get("field"), "_remedy": block.get("remedy")}
            text = f"Before {rule['before']}: check {rule['check']} (the gate blocked {act}: {block.get('message')}). Remedy: {block.get('remedy')}."
            rec = Experience(kind="safety", task=goal.task, condition={"task": goal.task, "lab_id": lab_id, "action": act, "code": code},
                             payload=payload, text=text, trial_id=traj["trial_id"], step_first=step, step_last=step, goal_text=goal.text())
            seen[key] = rec
            out.append(rec)
        for veto in traj.get("vetoes", []):
            act, reason = str(veto.get("action") or ""), (veto.get("reason") or "no reason given").strip()
            step = int(veto.get("step", 0))
            rule = {"before": act, "check": "human_veto", "remedy": "propose something else"}
            payload = {"code": "human.veto", "action": act, "rule": rule, "_reason": reason, "_by": veto.get("by")}
            # The reason is part of the condition: two different objections are two rules.
            cond = {"task": goal.task, "lab_id": lab_id, "action": act, "code": "human.veto", "reason": _norm(reason)}
            out.append(Experience(kind="safety", task=goal.task, condition=cond, payload=payload,
                                  text=f"A person vetoed {act}: {reason}", trial_id=traj["trial_id"], step_first=step, step_last=step, goal_text=goal.text()))
        return out


def _pour_loss_g(additions: list[dict[str, Any]], reagent: str) -> float:
    """Mean grams a pour of ``reagent`` fell short of its request (what stays wetting the tube)."""
    short = [float(a["requested_g"]) - float(a["mass_g"]) for a in additions if a["reagent"] == reagent and a.get("requested_g") is not None]
    return round(sum(short) / len(short), 4) if short else 0.0


#: The planner's first dose without a known strength is this fraction of the label-strength
#: dose (agents.policies.planner.FIRST_DOSE_HEDGE): its implied strength is 1 / 0.85.
PLANNER_FIRST_DOSE_HEDGE = 0.85


def _trusted_experience(traj: dict[str, Any], first_dose: dict[str, Any]) -> bool:
    """Whether the first dose was made with a remembered strength (so a miss means it is stale).

    The trial loop may pass ``used_experience`` (ids the proposals cited); without it, a dose
    whose implied strength is the planner's hedge of a label-strength dose was not one.
    """
    used = traj.get("used_experience")
    if used is not None:
        return bool(used)
    requested = first_dose.get("requested_k")
    return requested is not None and abs(requested * PLANNER_FIRST_DOSE_HEDGE - 1.0) > 0.02


def _limit_g(remedy: str) -> float | None:
    m = re.search(r"at most\s+([0-9.]+)\s*g", remedy or "")
    return float(m.group(1)) if m else None


def _norm(text: str) -> str:
    return " ".join(text.lower().split())[:80]


# --------------------------------------------------------------------------- LLM texts


@dataclass
class LLMStrategist(Strategist):
    """Deterministic payloads, texts written by a language model (OpenAI-compatible endpoint).

    One chat request per trial: the records as JSON in, ``{"texts": [...]}`` out, one short
    sentence per record. Any failure (network, timeout, malformed JSON, wrong count) keeps the
    deterministic texts and logs a warning: extraction must never lose a trial's experience.
    """

    base_url: str = "http://127.0.0.1:8080/v1"
    model: str = "default"
    api_key: str = ""
    timeout_s: float = 60.0
    name: str = "llm"

    def extract(self, trajectory: dict[str, Any], goal: Goal, lab_id: str) -> list[Experience]:
        records = super().extract(trajectory, goal, lab_id)
        if not records:
            return records
        try:
            texts = self._texts(records, goal, trajectory)
        except Exception as exc:  # noqa: BLE001 - any failure falls back to the deterministic text
            log.warning("LLM strategist: keeping deterministic texts (%s)", exc)
            return records
        for rec, text in zip(records, texts):
            rec.text = text
        return records

    def _texts(self, records: list[Experience], goal: Goal, trajectory: dict[str, Any]) -> list[str]:
        items = [{"kind": r.kind, "condition": r.condition, "payload": r.payload, "draft": r.text} for r in records]
        messages = [
            {"role": "system", "content": (
                "You write lab-notebook experience for a robot chemist. For each record, write one short, "
                "factual sentence (at most 30 words) that a person or an agent can act on. Use only the "
                "numbers given. Answer with JSON: {\"texts\": [one string per record, same order]}.")},
            {"role": "user", "content": json.dumps({"goal": goal.text(), "success": bool(trajectory.get("success")), "records": items}, default=str)},
        ]
        reply = chat_completion(self.base_url, self.model, self.api_key, messages, self.timeout_s)
        texts = json.loads(_json_block(reply))["texts"]
        if not isinstance(texts, list) or len(texts) != len(records) or not all(isinstance(t, str) and t.strip() for t in texts):
            raise ValueError(f"expected {len(records)} texts, got {texts!r:.200}")
        return [t.strip()[:400] for t in texts]


def chat_completion(base_url: str, model: str, api_key: str, messages: list[dict[str, str]], timeout_s: float) -> str:
    """One chat-completions request through the LLM policy's client; returns the reply text.

    (``agents.policies.llm_client.ChatClient``: retries, error codes. Where that module is not
    installed, a bare httpx request does the same.)
    """
    try:
        from agents.policies.llm_client import ChatClient
    except ImportError:
        ChatClient = None  # noqa: N806
    if ChatClient is not None:
        client = ChatClient(base_url=base_url, model=model, api_key=api_key, timeout_s=timeout_s)
        try:
            reply = client.chat(messages, max_tokens=1024, response_format={"type": "json_object"})
        finally:
            client.close()
        if not reply.content:
            raise ValueError("the model's reply has no text")
        return reply.content
    import httpx

    headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
    resp = httpx.post(f"{base_url.rstrip('/')}/chat/completions", headers=headers, timeout=timeout_s,
                      json={"model": model, "messages": messages, "temperature": 0})
    resp.raise_for_status()
    return resp.json()["choices"][0]["message"]["content"]


def _json_block(text: str) -> str:
    m = re.search(r"\{.*\}", text, re.S)
    if not m:
        raise ValueError("no JSON object in the reply")
    return m.group(0)


# --------------------------------------------------------------------------- module entry point

_current: Strategist = Strategist()


def extract(trajectory: dict[str, Any], goal: Goal, lab_id: str) -> list[Experience]:
    """Experience from one trial, by the strategist in use (deterministic unless set)."""
    return _current.extract(trajectory, goal, lab_id)


def current() -> Strategist:
    return _current


@contextlib.contextmanager
def using(strategist: Strategist) -> Iterator[Strategist]:
    """Use ``strategist`` for every trial in this block (``labconsole evolve --strategist llm``)."""
    global _current
    previous, _current = _current, strategist
    try:
        yield strategist
    finally:
        _current = previous
