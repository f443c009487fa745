"""Household experience: what the Strategist extracts from an episode, and how the player and
the prompt read it back. Compact and general, so that it transfers to rooms never seen:

- skill: one procedure per task type ("find > take > heat at microwave > place"), confirmed
  by every win of that type (a different procedure contradicts it);
- strategy: where objects of a type lie, one record per object type, with no room in it: per
  receptacle type, how many instances were looked into and how many held an object of the
  type. An episode updates (merges into) the record of each wanted type and of every type the
  bank already has a record of and saw this time (a player who needed an apple once notes
  where apples lie); a known type not seen is not confirmed by the looks that missed it, and
  fades; types no task wanted are not kept. One more record (``object: "any"``) counts the same for
  any wanted object: the prior for a type never wanted before, and for an unseen room;
- safety: failure lessons, one per situation: not found / found but out of steps (per task
  type), a gate rule (per code).

Retrieval is state-paired: strategy by the wanted object (and the prior), skill and safety by
task type, object and room kind; the bank's goal text is the task sentence. Credit: the
strategy records that ordered a search are reinforced by a win and weakened by a loss in
which the object was never found.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

from memory import Experience, Retrieved

from agents.household.goal import HouseholdGoal
from agents.household.player import SearchAdvice
from agents.household.state import TextState, kind_of

TASK = "alfworld"
#: The object type of the prior records (finds of any wanted object, per receptacle type).
ANY = "any"
#: Pseudo-count of the prior when an object's own finds are few (Laplace-style smoothing).
PRIOR_WEIGHT = 2.0


def features(goal: HouseholdGoal, state: TextState) -> dict[str, str]:
    """The retrieval query's state features for skill and safety: task type, object, room kind."""
    return {"task_type": goal.task_type, "object": goal.obj, "room": state.room}


def wanted_types(goal: HouseholdGoal) -> list[str]:
    """The object types the task has to find (the lamp too when it is a look-at task)."""
    return [goal.obj] + ([goal.target] if goal.task_type == "look_at_obj_in_light" else [])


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
    """An episode's record, the household's trajectory: goal, notes, steps, outcome, and the
    search advice its retrieval gave. The outer loop reads it as it reads a lab trajectory
    (``trial_id``, ``success``, ``used_experience()``)."""

    goal: HouseholdGoal
    state: TextState
    steps: list[StepRecord] = field(default_factory=list)
    won: bool = False
    trial_id: str = ""
    advice: SearchAdvice = field(default_factory=SearchAdvice)

    @property
    def success(self) -> bool:
        return self.won

    def used_experience(self) -> list[str]:
        """The retrieved records the outcome speaks for or against (``credit``)."""
        return credit(self, self.advice)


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


def _counts(payload: dict[str, Any] | None, key: str) -> dict[str, int]:
    return {str(k): int(v) for k, v in ((payload or {}).get(key) or {}).items()}


def strategy_record(obj: str, found: dict[str, int], looked: dict[str, int], episodes: int,
                    common: dict[str, Any]) -> Experience:
    """The one strategy record of an object type: per receptacle type, how many instances were
    looked into and in how many an object of the type lay (`ANY`: any wanted object)."""
    best = sorted(looked, key=lambda r: (-(found.get(r, 0) + 0.5) / (looked[r] + 1), r))
    where = ", ".join(f"{r} {found.get(r, 0)}/{looked[r]}" for r in best if found.get(r, 0))[:300]
    label = "wanted objects" if obj == ANY else f"a {obj}"
    return Experience(kind="strategy", task=TASK, condition={"object": obj},
                      payload={"object": obj, "_episodes": episodes,
                               "_found": dict(sorted(found.items())), "_looked": dict(sorted(looked.items()))},
                      text=f"{label} found at (instances with it / looked into): {where or 'nowhere yet'}",
                      goal_text=f"find a {obj}" if obj != ANY else "find an object", **common)


def looks(state: TextState, obj_type: str | None, types: Iterable[str] | None = None) -> tuple[dict[str, int], dict[str, int]]:
    """(found, looked) per receptacle type in this episode: receptacles looked into, and those
    where an object of `obj_type` (of any of `types`) lay when first seen."""
    wanted = {obj_type} if obj_type else set(types or ())
    found: dict[str, int] = {}
    looked: dict[str, int] = {}
    holders = {loc for obj, loc in state.found_at.items() if kind_of(obj) in wanted}
    for r in state.receptacles:
        if r not in state.looked_into:
            continue
        t = kind_of(r)
        looked[t] = looked.get(t, 0) + 1
        if r in holders:
            found[t] = found.get(t, 0) + 1
    return found, looked


def found_types(goal: HouseholdGoal, state: TextState) -> dict[str, list[str]]:
    """Per wanted object type, the receptacle types where an object of it was seen."""
    out: dict[str, list[str]] = {}
    for t in wanted_types(goal):
        out[t] = list(dict.fromkeys(kind_of(loc) for obj, loc in state.found_at.items() if kind_of(obj) == t))
    return out


def extract(ep: Episode, known: dict[str, dict[str, Any]] | None = None) -> list[Experience]:
    """The Strategist: (skill, strategy, safety) experience of one finished episode.

    `known`: the payloads of the strategy records the bank holds, by object type. The wanted
    types, the prior (`ANY`) and every known type the episode saw get their record with this
    episode's looks added to its counts (each such update confirms the record); a known type
    it never saw is left to fade; types no task wanted are not kept.
    """
    g, s = ep.goal, ep.state
    known = known or {}
    last = ep.steps[-1].step if ep.steps else 0
    common = {"trial_id": ep.trial_id or None, "step_first": 1 if ep.steps else None, "step_last": last or None}
    out: list[Experience] = []
    if ep.won:
        proc = " > ".join(_procedure(ep))
        out.append(Experience(kind="skill", task=TASK, condition={"task_type": g.task_type},
                              payload={"procedure": proc}, text=f"to {g.task_type.replace('_', ' ')}: {proc}",
                              goal_text=g.text, **common))
    wanted = wanted_types(g)
    for t in dict.fromkeys([*wanted, ANY, *known]):
        found, looked = looks(s, None, wanted) if t == ANY else looks(s, t)
        if not looked or (t not in wanted and t != ANY and not found):
            continue  # a known type this episode never saw is not confirmed by looks that missed it
        old = known.get(t)
        f, l = _counts(old, "_found"), _counts(old, "_looked")
        for r, n in looked.items():
            l[r] = l.get(r, 0) + n
        for r, n in found.items():
            f[r] = f.get(r, 0) + n
        out.append(strategy_record(t, f, l, int((old or {}).get("_episodes", 0)) + 1, common))
    if not ep.won:
        missing = [t for t, recs in found_types(g, s).items() if not recs]
        searched = sorted({kind_of(r) for r in s.looked_into})
        if missing:
            out.append(Experience(kind="safety", task=TASK, condition={"lesson": "not_found", "task_type": g.task_type},
                                  payload={"lesson": "not_found", "_object": missing[0], "_searched": searched},
                                  text=f"to {g.task_type.replace('_', ' ')}: searching the likeliest places first can still miss "
                                       f"(a {missing[0]} was not at {', '.join(searched) or 'the first places'}): keep to unsearched ones",
                                  goal_text=g.text, **common))
        else:
            out.append(Experience(kind="safety", task=TASK, condition={"lesson": "ran_out_of_steps", "task_type": g.task_type},
                                  payload={"lesson": "ran_out_of_steps"},
                                  text=f"to {g.task_type.replace('_', ' ')}: the object was found but the steps ran out: "
                                       f"go straight to the {g.appliance or 'target'} once holding it",
                                  goal_text=g.text, **common))
    for code, remedy in dict.fromkeys((st.code, st.remedy) for st in ep.steps if not st.allowed and st.code):
        out.append(Experience(kind="safety", task=TASK, condition={"code": code},
                              payload={"rule": code}, text=f"the gate blocks {code}: {remedy.split(';')[0]}",
                              goal_text=g.text, **common))
    return out


def credit(ep: Episode, advice: SearchAdvice) -> list[str]:
    """Ids of the retrieved records the episode's outcome speaks for or against.

    Won: the strategy records that ordered the search (it found what it wanted). Lost with a
    wanted object never found: the same records (the order they gave did not find it). Lost
    after finding everything: none (the search was not what failed).
    """
    if not ep.won and all(found_types(ep.goal, ep.state).values()):
        return []
    return advice.used_ids()


def chances(payload: dict[str, Any], prior: dict[str, float] | None, base: float) -> dict[str, float]:
    """Per receptacle type, the estimated chance that one instance holds the object: its finds
    over its looks, smoothed towards `prior` (or `base`) with two pseudo-looks."""
    f, l = _counts(payload, "_found"), _counts(payload, "_looked")
    out = {}
    for r in dict.fromkeys([*l, *(prior or {})]):
        q = (prior or {}).get(r, base)
        out[r] = (f.get(r, 0) + PRIOR_WEIGHT * q) / (l.get(r, 0) + PRIOR_WEIGHT)
    return out


def advice_from(goal: HouseholdGoal, hits: Sequence[Retrieved]) -> SearchAdvice:
    """Search weights per wanted object type from retrieved strategy records (or MemP workflows).

    A receptacle type's weight is the estimated chance that one instance of it holds the
    object: the object's own record's finds over looks, smoothed towards the prior record
    (any wanted object), so an object never wanted before is searched where wanted things
    usually were. MemP workflows give a ranking: one vote per workflow that found the object
    there, weighted by retrieval score.
    """
    advice = SearchAdvice()
    records = {h.experience.payload.get("object"): h.experience for h in hits
               if h.experience.kind == "strategy" and "_looked" in h.experience.payload}
    prior_rec = records.get(ANY)
    prior = None
    if prior_rec is not None:
        f, l = _counts(prior_rec.payload, "_found"), _counts(prior_rec.payload, "_looked")
        base = (sum(f.values()) + 1.0) / (sum(l.values()) + 2.0)
        prior = chances(prior_rec.payload, None, base)
    for t in wanted_types(goal):
        rec = records.get(t)
        votes: dict[str, float] = {}
        ids: list[str] = []
        for h in hits:  # MemP
            e = h.experience
            if e.payload.get("workflow") is not None:
                for ft, fr in (e.payload.get("found") or {}).items():
                    if ft == t:
                        votes[fr] = votes.get(fr, 0.0) + max(0.1, h.score)
                        ids.append(e.id)
        if votes:
            advice.order[t] = sorted(votes, key=lambda r: -votes[r])
            advice.sources[t] = list(dict.fromkeys(ids))
            continue
        if rec is None and prior is None:
            continue
        weights = chances(rec.payload, prior, 0.1) if rec is not None else dict(prior or {})
        advice.weights[t] = weights
        advice.order[t] = sorted(weights, key=lambda r: (-weights[r], r))
        advice.sources[t] = [e.id for e in (rec, prior_rec) if e is not None]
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
