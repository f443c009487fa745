"""The gate for text commands: Gamma(s_t, a_t) = procedural AND interface, checked before dispatch.

- procedural: consistent with progress as the agent's own notes (`TextState`) tell it: no taking
  while the hands are full, no heating/cleaning/cooling/placing an object it does not hold, no
  lamp without the object in hand, no placing the object before its transform, no taking back
  an object already placed, no walking to where it already stands;
- interface: the command must be one of the game's admissible commands.

Procedural rules are checked first because their remedies are specific ("move the mug 1 to
the countertop 2 first"); a block is a structured verdict that goes back to the Operator.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import asdict, dataclass
from typing import Any

from agents.household.goal import HouseholdGoal
from agents.household.state import TextState, kind_of

_TAKE = re.compile(r"^take (?P<obj>[a-z]+ \d+) from (?P<loc>[a-z]+ \d+)$")
_MOVE = re.compile(r"^move (?P<obj>[a-z]+ \d+) to (?P<loc>[a-z]+ \d+)$")
_TRANSFORM = re.compile(r"^(?P<verb>heat|cool|clean) (?P<obj>[a-z]+ \d+) with (?P<loc>[a-z]+ \d+)$")
_USE = re.compile(r"^use (?P<lamp>[a-z]+ \d+)$")
_GO = re.compile(r"^go to (?P<loc>[a-z]+ \d+)$")


@dataclass(frozen=True)
class CommandVerdict:
    """``allowed``; on a block: ``layer`` (procedural | interface), ``code``, ``message``, ``remedy``."""

    allowed: bool
    command: str
    layer: str | None = None
    code: str | None = None
    message: str = ""
    remedy: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _block(command: str, layer: str, code: str, message: str, remedy: str) -> CommandVerdict:
    return CommandVerdict(False, command, layer, code, message, remedy)


class CommandGate:
    """Checks one command against the goal, the agent's notes and the admissible commands."""

    def __init__(self, goal: HouseholdGoal):
        self.goal = goal

    def check(self, state: TextState, command: str) -> CommandVerdict:
        cmd = " ".join(command.strip().lower().split())
        verdict = self._procedural(state, cmd)
        if verdict is not None:
            return verdict
        if cmd not in state.admissible:
            close = difflib.get_close_matches(cmd, list(state.admissible), n=3, cutoff=0.5)
            hint = f"closest admissible: {', '.join(close)}" if close else "choose one of the admissible commands"
            return _block(cmd, "interface", "intf.not_admissible", f"{cmd!r} is not an admissible command here", hint)
        return CommandVerdict(True, cmd)

    def _procedural(self, s: TextState, cmd: str) -> CommandVerdict | None:
        g = self.goal
        held = s.holding
        if m := _TAKE.match(cmd):
            obj = m.group("obj")
            if held is not None:
                here = s.location or "a receptacle"
                return _block(cmd, "procedural", "proc.hands_full", f"already holding {held}; one object at a time",
                              f"move {held} to {here} first")
            if obj in s.placed and kind_of(obj) == g.obj and kind_of(s.placed[obj]) == g.target:
                return _block(cmd, "procedural", "proc.undo_placement", f"{obj} is already where the task wants it",
                              f"find another {g.obj}" if g.count > 1 else "the task needs nothing more of it")
        elif m := _MOVE.match(cmd):
            obj, loc = m.group("obj"), m.group("loc")
            if held != obj:
                return _block(cmd, "procedural", "proc.not_holding", f"not holding {obj}", f"take {obj} first")
            needs = g.appliance is not None and kind_of(obj) == g.obj and kind_of(loc) == g.target
            if needs and s.transformed.get(obj) != g.task_type:
                return _block(cmd, "procedural", "proc.place_before_transform",
                              f"{obj} must be {g.task_type}ed before it goes to {loc}",
                              f"{g.task_type} {obj} with a {g.appliance} first")
        elif m := _TRANSFORM.match(cmd):
            obj = m.group("obj")
            if held != obj:
                return _block(cmd, "procedural", "proc.not_holding", f"not holding {obj}", f"take {obj} first")
        elif m := _USE.match(cmd):
            if g.task_type == "look_at_obj_in_light" and (held is None or kind_of(held) != g.obj):
                return _block(cmd, "procedural", "proc.lamp_without_object", f"the lamp is for looking at a {g.obj}",
                              f"take a {g.obj} first, then use {m.group('lamp')}")
        elif m := _GO.match(cmd):
            if m.group("loc") == s.location:
                return _block(cmd, "procedural", "proc.already_here", f"already at {s.location}",
                              "act here (take, open, move) or go elsewhere")
        return None
