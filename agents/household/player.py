"""The offline deterministic player: a real player of the text game, for users without a model.

Each step it reads its notes (`TextState`) and the goal and picks the next command of the task
type's procedure: find the object (searching receptacles), take it, transform it at the
appliance (heat, cool, clean) or bring it to a lamp, and move it to the target. Where to search
is the only thing experience changes: without memory the receptacles are searched in the fixed
order the room was described in; with memory the receptacle types that the retrieved
experience ranks first for this object are searched first (`SearchAdvice`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from agents.household.goal import HouseholdGoal
from agents.household.state import TextState, kind_of

LAMPS = ("desklamp", "floorlamp")


@dataclass
class SearchAdvice:
    """Where to search first, per object type, and the experience behind it.

    `weights` (object type -> receptacle type -> estimated chance that one instance holds it)
    orders the search when present; `order` is the same ranking as a list (and the whole advice when only
    a ranking is known).
    """

    order: dict[str, list[str]] = field(default_factory=dict)  # object type -> receptacle types, best first
    sources: dict[str, list[str]] = field(default_factory=dict)  # object type -> experience ids used
    weights: dict[str, dict[str, float]] = field(default_factory=dict)

    def ranked(self, obj_type: str) -> list[str]:
        return self.order.get(obj_type, [])

    def used_ids(self) -> list[str]:
        return list(dict.fromkeys(i for ids in self.sources.values() for i in ids))

    def to_dict(self) -> dict[str, list[str]]:
        return {k: list(v) for k, v in self.order.items()}


@dataclass(frozen=True)
class Proposal:
    intent: str
    command: str


def search_order(state: TextState, obj_type: str, advice: SearchAdvice | None, last: str | None = None) -> list[str]:
    """Receptacles in the order to search them for `obj_type`.

    Fixed order: as the room was described. With weights (the estimated chance that one
    instance of a receptacle type holds the object), the likeliest receptacles come first;
    with only a ranking, the advised types come first in the advised order. Ties and unadvised
    types keep the room's order; `last` (the target type) goes to the end.
    """
    fixed = list(state.receptacles)
    weights = advice.weights.get(obj_type) if advice else None
    if weights:
        def wkey(r: str) -> tuple[int, float, int]:
            t = kind_of(r)
            return (1 if t == last else 0, -weights.get(t, 0.0), fixed.index(r))
        return sorted(fixed, key=wkey)
    ranked = advice.ranked(obj_type) if advice else []
    rank = {t: i for i, t in enumerate(ranked)}
    def key(r: str) -> tuple[int, int, int]:
        t = kind_of(r)
        return (1 if t == last else 0, rank.get(t, len(rank)), fixed.index(r))
    return sorted(fixed, key=key)


class HouseholdPlayer:
    """Proposes one command per step from the goal, the notes and the search advice."""

    name = "planner"

    def __init__(self, goal: HouseholdGoal, advice: SearchAdvice | None = None):
        self.goal = goal
        self.advice = advice or SearchAdvice()

    def propose(self, s: TextState) -> Proposal:
        g = self.goal
        held = s.holding
        if g.task_type == "look_at_obj_in_light":
            if held is None or kind_of(held) != g.obj:
                if held is not None:
                    return self._put_down(s, held)
                return self._acquire(s, g.obj)
            return self._use_lamp(s)
        if held is not None and kind_of(held) != g.obj:
            return self._put_down(s, held)
        if held is None:
            # The target type is searched last (an object already there is not taken back), except
            # for a task that transforms it: a knife lying on the countertop it must end on can
            # be taken, cleaned and put back.
            return self._acquire(s, g.obj, last=None if g.appliance else g.target)
        if g.appliance and s.transformed.get(held) != g.task_type:
            return self._transform(s, held)
        return self._place(s, held)

    # ------------------------------------------------------------ parts of the procedure

    def _go_or_open(self, s: TextState, loc: str, why: str) -> Proposal | None:
        if s.location != loc and f"go to {loc}" in s.admissible:
            return Proposal(f"go to {loc} {why}", f"go to {loc}")
        if s.location != loc:  # not reachable by walking: it stands where we stand (drawer 9 and 8)
            if f"open {loc}" in s.admissible:
                return Proposal(f"open {loc} next to us {why}", f"open {loc}")
            if loc not in s.examined and f"examine {loc}" in s.admissible:
                return Proposal(f"examine {loc} next to us {why}", f"examine {loc}")
            return None
        if loc in s.closed and f"open {loc}" in s.admissible:
            return Proposal(f"open {loc} {why}", f"open {loc}")
        return None

    def _acquire(self, s: TextState, obj_type: str, last: str | None = None) -> Proposal:
        seen = s.where_seen(obj_type)
        if last is not None:  # never take back what is already in a target receptacle
            seen = [(o, loc) for o, loc in seen if kind_of(loc) != last] or seen
            seen = [(o, loc) for o, loc in seen if o not in s.placed]
        here = [(o, loc) for o, loc in seen if loc == s.location]
        if here:
            obj, loc = here[0]
            return Proposal(f"take the {obj_type} found here", f"take {obj} from {loc}")
        if seen:
            obj, loc = seen[0]
            step = self._go_or_open(s, loc, f"where a {obj_type} was seen")
            if step is not None:
                return step
        for r in search_order(s, obj_type, self.advice, last):
            if s.searched(r):
                continue
            step = self._go_or_open(s, r, f"to search for a {obj_type}")
            if step is not None:
                return step
        return Proposal(f"no {obj_type} found anywhere; look around", "look")

    def _put_down(self, s: TextState, held: str) -> Proposal:
        here = s.location
        if here and f"move {held} to {here}" in s.admissible:
            return Proposal(f"put {held} down to free the hands", f"move {held} to {here}")
        for r in s.receptacles:
            if r not in s.closed:
                return Proposal(f"go to {r} to put {held} down", f"go to {r}")
        return Proposal("nowhere to put it down", "look")

    def _transform(self, s: TextState, held: str) -> Proposal:
        g = self.goal
        appliances = [r for r in s.receptacles if kind_of(r) == g.appliance]
        if not appliances:
            return Proposal(f"no {g.appliance} in this room", "look")
        app = s.location if s.location in appliances else appliances[0]
        step = self._go_or_open(s, app, f"to {g.task_type} the {g.obj}") if s.location != app else None
        if step is not None:
            return step
        return Proposal(f"{g.task_type} {held} with {app}", f"{g.task_type} {held} with {app}")

    def _place(self, s: TextState, held: str) -> Proposal:
        g = self.goal
        targets = [r for r in s.receptacles if kind_of(r) == g.target]
        if not targets:
            return Proposal(f"no {g.target} in this room", "look")
        placed_in = [loc for o, loc in s.placed.items() if kind_of(o) == g.obj and kind_of(loc) == g.target]
        target = placed_in[0] if placed_in else (s.location if s.location in targets else targets[0])
        step = self._go_or_open(s, target, f"to put the {g.obj} there")
        if step is not None:
            return step
        return Proposal(f"put {held} in {target}", f"move {held} to {target}")

    def _use_lamp(self, s: TextState) -> Proposal:
        lamps = [(o, loc) for t in LAMPS for o, loc in s.where_seen(t)]
        preferred = [p for p in lamps if kind_of(p[0]) == self.goal.target] or lamps
        if preferred:
            lamp, loc = preferred[0]
            if s.location == loc:
                return Proposal(f"look at the {self.goal.obj} under {lamp}", f"use {lamp}")
            return Proposal(f"go to {loc} where {lamp} is", f"go to {loc}")
        for r in search_order(s, self.goal.target, self.advice):
            if s.searched(r):
                continue
            step = self._go_or_open(s, r, f"to search for a {self.goal.target}")
            if step is not None:
                return step
        return Proposal("no lamp found anywhere; look around", "look")
