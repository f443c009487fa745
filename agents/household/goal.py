"""The household task, parsed from the game's own sentence ("Your task is to: ...").

ALFWorld phrases six task types with two templates each; the parse needs only the text a
player reads. Object and receptacle names are the game's lower-case type names ("spraybottle",
"diningtable"), without instance numbers.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

TASK_TYPES = ("pick_and_place", "look_at_obj_in_light", "clean", "heat", "cool", "pick_two")
#: The appliance each transforming task type needs, by receptacle type.
APPLIANCE = {"clean": "sinkbasin", "heat": "microwave", "cool": "fridge"}
#: The command verb of each transform.
VERB = {"clean": "clean", "heat": "heat", "cool": "cool"}

_W = r"([a-z]+)"
_PATTERNS: tuple[tuple[str, str], ...] = (
    ("clean", rf"put a clean {_W} (?:in|on) {_W}"),
    ("clean", rf"clean (?:a|some) {_W} and put it (?:in|on) {_W}"),
    ("heat", rf"put a hot {_W} (?:in|on) {_W}"),
    ("heat", rf"heat (?:a|some) {_W} and put it (?:in|on) {_W}"),
    ("cool", rf"put a cool {_W} (?:in|on) {_W}"),
    ("cool", rf"cool (?:a|some) {_W} and put it (?:in|on) {_W}"),
    ("pick_two", rf"put two {_W} (?:in|on) {_W}"),
    ("pick_two", rf"find two {_W} and put them (?:in|on) {_W}"),
    ("look_at_obj_in_light", rf"look at (?:a |some |the )?{_W} under the {_W}"),
    ("look_at_obj_in_light", rf"examine the {_W} with the {_W}"),
    ("pick_and_place", rf"put (?:a|some) {_W} (?:in|on) {_W}"),
)


class GoalParseError(ValueError):
    """The task sentence matches none of ALFWorld's templates."""


@dataclass(frozen=True)
class HouseholdGoal:
    """``task_type`` (one of TASK_TYPES), the object type to handle, and the target: the
    receptacle type to put it in, or the lamp type for look_at_obj_in_light."""

    task_type: str
    obj: str
    target: str
    text: str

    @property
    def count(self) -> int:
        """How many objects must end in the target."""
        return 2 if self.task_type == "pick_two" else 1

    @property
    def appliance(self) -> str | None:
        return APPLIANCE.get(self.task_type)

    def to_dict(self) -> dict[str, str]:
        return {"task_type": self.task_type, "object": self.obj, "target": self.target, "text": self.text}


def task_sentence(observation: str) -> str:
    """The task part of the first observation ("put some spraybottle on toilet")."""
    m = re.search(r"Your task is to:\s*(.+)", observation)
    if not m:
        raise GoalParseError("the observation has no 'Your task is to:' sentence")
    return m.group(1).strip().rstrip(".").strip()


def parse_goal(observation: str) -> HouseholdGoal:
    """Parse the task from the first observation (or from the bare task sentence)."""
    text = task_sentence(observation) if "Your task is to" in observation else observation.strip().rstrip(".")
    low = text.lower()
    for task_type, pattern in _PATTERNS:
        m = re.fullmatch(pattern, low)
        if m:
            return HouseholdGoal(task_type, m.group(1), m.group(2), text)
    raise GoalParseError(f"cannot read the task {text!r}: it matches none of ALFWorld's task templates")
