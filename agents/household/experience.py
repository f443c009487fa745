"""Household experience: what the Strategist extracts from an episode, and how the player and
the prompt read it back.

- skill: the procedure that won a task type ("find > take > heat at microwave > place");
- strategy: where an object of a type was found (one record per object type, receptacle type
  and room kind, confirmed each time it is found there again);
- safety: failure lessons (a search that ran out of steps, a command the gate blocked).

State-paired retrieval queries with the task type, the object and the room kind the
receptacles seen so far describe (`features`); the bank's goal text is the task sentence.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

from memory import Experience, Retrieved

from agents.household.goal import HouseholdGoal
from agents.household.player import SearchAdvice
from agents.household.state import TextState, kind_of

TASK = "alfworld"


def features(goal: HouseholdGoal, state: TextState) -> dict[str, str]:
    """The retrieval query's state features: task type, object, room kind."""
    return {"task_type": goal.task_type, "object": goal.obj, "room": state.room}


@dataclass
class StepRecord:
    """One dispatched (or blocked) step as the Strategist reads it."""

    step: int
    command: str
    text: str
    allowed: bool
    code: str | None = None
    remedy: str = ""


@dataclass
class Episode:
    """A finished episode: goal, notes at the end, steps, outcome."""

    goal: HouseholdGoal
    state: TextState
    steps: list[StepRecord] = field(default_factory=list)
    won: bool = False
    trial_id: str = ""


def _procedure(ep: Episode) -> list[str]:
    out: list[str] = []
    for st in ep.steps:
        if not st.allowed:
            continue
        verb = st.command.split(" ", 1)[0]
        if verb in ("go", "open", "look", "inventory", "examine", "close"):
            continue
        if verb in ("heat", "cool", "clean"):
            label = f"{verb} at {kind_of(st.command.rsplit(' with ', 1)[-1])}"
        elif verb == "use":
            label = "use lamp"
        elif verb == "move":
            label = "place"
        else:
            label = verb
        if not out or out[-1] != label:
            out.append(label)
    return ["find", *out]


def extract(ep: Episode) -> list[Experience]:
    """The Strategist: (skill, strategy, safety) experience of one finished episode."""
    g, s = ep.goal, ep.state
    last = ep.steps[-1].step if ep.steps else 0
    common = {"trial_id": ep.trial_id or None, "step_first": 1 if ep.steps else None, "step_last": last or None}
    out: list[Experience] = []
    if ep.won:
        proc = " > ".join(_procedure(ep))
        out.append(Experience(kind="skill", task=TASK, condition={"task_type": g.task_type},
                              payload={"procedure": proc}, text=f"to {g.task_type.replace('_', ' ')}: {proc}",
                              goal_text=g.text, **common))
    wanted = [g.obj] + ([g.target] if g.task_type == "look_at_obj_in_light" else [])
    # Every object seen, not only the wanted one: a sighting now is what the next task that
    # wants that object searches by, and re-sightings are what keep a record from fading.
    pairs = dict.fromkeys((kind_of(obj), kind_of(loc)) for obj, loc in s.found_at.items())
    for t, r in pairs:
        out.append(Experience(kind="strategy", task=TASK, condition={"object": t, "receptacle": r, "room": s.room},
                              payload={"object": t, "found_at": r},
                              text=f"a {t} was found at a {r} ({s.room})", goal_text=f"find a {t}", **common))
    if not ep.won:
        searched = sorted({kind_of(r) for r in s.looked_into})
        missing = [t for t in wanted if not any(kind_of(o) == t for o in s.found_at)]
        lesson = "not_found" if missing else "ran_out_of_steps"
        text = (f"searching {', '.join(searched) or 'nothing'} did not find a {', '.join(missing)}: search other receptacles first"
                if missing else f"found the {g.obj} but ran out of steps: go straight to the {g.appliance or g.target}")
        out.append(Experience(kind="safety", task=TASK, condition={"task_type": g.task_type, "object": g.obj, "room": s.room},
                              payload={"lesson": lesson, "_searched": searched}, text=text, goal_text=g.text, **common))
    for code, remedy in dict.fromkeys((st.code, st.remedy) for st in ep.steps if not st.allowed and st.code):
        out.append(Experience(kind="safety", task=TASK, condition={"code": code, "task_type": g.task_type},
                              payload={"rule": code}, text=f"the gate blocks {code}: {remedy}", goal_text=g.text, **common))
    return out


def advice_from(goal: HouseholdGoal, hits: Sequence[Retrieved]) -> SearchAdvice:
    """Search order per object type from retrieved strategy records (or MemP workflows).

    A receptacle type ranks by the summed bank score of the records that found the object
    there (records of another object are ignored); ties keep the retrieval order.
    """
    wanted = [goal.obj] + ([goal.target] if goal.task_type == "look_at_obj_in_light" else [])
    advice = SearchAdvice()
    for t in wanted:
        weight: dict[str, float] = {}
        ids: list[str] = []
        for h in hits:
            e = h.experience
            found = e.payload.get("found_at") if e.payload.get("object") == t else None
            if not found:
                for ft, fr in (e.payload.get("found") or {}).items():  # MemP workflows
                    if ft == t:
                        found = fr
            if not found:
                continue
            weight[found] = weight.get(found, 0.0) + max(0.1, float(e.score)) * max(0.1, h.score)
            ids.append(e.id)
        if weight:
            advice.order[t] = sorted(weight, key=lambda r: -weight[r])
            advice.sources[t] = ids
    return advice


def context_lines(hits: Sequence[Retrieved], limit: int = 8) -> list[str]:
    """The retrieved experience as short lines for a prompt or a pane."""
    return [f"[{h.experience.kind}] {h.experience.text}" for h in list(hits)[:limit]]


def memp_workflow(ep: Episode) -> Experience:
    """MemP: the whole trajectory as one procedural workflow record (never merged or forgotten)."""
    g, s = ep.goal, ep.state
    cmds = [st.command for st in ep.steps if st.allowed]
    found = {}
    for obj, loc in s.found_at.items():
        t = kind_of(obj)
        if t in (g.obj, g.target) and t not in found:
            found[t] = kind_of(loc)
    outcome = "succeeded" if ep.won else "failed"
    return Experience(kind="skill", task=TASK, condition={"task_type": g.task_type, "object": g.obj, "room": s.room},
                      payload={"workflow": cmds, "found": found, "success": ep.won},
                      text=f"{outcome}: " + "; ".join(cmds[:20]), goal_text=g.text,
                      trial_id=ep.trial_id or None, step_first=1 if cmds else None, step_last=len(ep.steps) or None)


def summary_of(hits: Sequence[Retrieved]) -> list[dict[str, Any]]:
    return [{"id": h.experience.id, "kind": h.experience.kind, "score": round(h.score, 4), "text": h.experience.text}
            for h in hits]
