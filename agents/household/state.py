"""The text state the agent keeps: where it is, what it saw where, what it holds, what it did.

Built only from observation text, the admissible commands and the inventory the world infers,
as a player would keep notes. ``update`` is the Observer's ``s_{t+1} = U(s_t, a_t, y_{t+1})``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

_NUM = re.compile(r"^(?P<type>[a-z]+) \d+$")
_SEE = re.compile(r"you see (?P<items>.+?)\.(?:\s|$)", re.IGNORECASE)
_ON = re.compile(r"On the (?P<loc>[a-z]+ \d+), you see (?P<items>.+?)\.(?:\s|$)")
_IN = re.compile(r"The (?P<loc>[a-z]+ \d+) is open\. In it, you see (?P<items>.+?)\.(?:\s|$)")
_ARRIVE = re.compile(r"You arrive at (?:loc \d+\. )?(?:the )?(?P<loc>[a-z]+ \d+)\.")
_CLOSED = re.compile(r"The (?P<loc>[a-z]+ \d+) is closed\.")
_OPEN = re.compile(r"You open the (?P<loc>[a-z]+ \d+)\.")
_PICK = re.compile(r"You pick up the (?P<obj>[a-z]+ \d+) from the (?P<loc>[a-z]+ \d+)\.")
_MOVE = re.compile(r"You (?:move|put) the (?P<obj>[a-z]+ \d+) (?:to|in|on|in/on) the (?P<loc>[a-z]+ \d+)\.")
_TRANSFORM = re.compile(r"You (?P<verb>heat|cool|clean) the (?P<obj>[a-z]+ \d+) using the (?P<loc>[a-z]+ \d+)\.")
_USE = re.compile(r"You turn on the (?P<lamp>[a-z]+ \d+)\.")

#: Receptacle types that say which kind of room this is.
ROOM_MARKERS = (("toilet", "bathroom"), ("bathtubbasin", "bathroom"), ("fridge", "kitchen"), ("stoveburner", "kitchen"),
                ("bed", "bedroom"), ("sofa", "livingroom"), ("armchair", "livingroom"))


def kind_of(name: str) -> str:
    """The type of an instance name: ``"cabinet 4" -> "cabinet"``."""
    m = _NUM.match(name.strip())
    return m.group("type") if m else name.strip()


def parse_items(listing: str) -> list[str]:
    """``"a cabinet 4, a cabinet 3, and a toaster 1"`` -> ``["cabinet 4", "cabinet 3", "toaster 1"]``."""
    if listing.strip().lower() == "nothing":
        return []
    out = []
    for part in re.split(r",\s*|\s+and\s+", listing):
        part = re.sub(r"^(?:and\s+)?(?:a|an|the)\s+", "", part.strip())
        if _NUM.match(part):
            out.append(part)
    return out


def room_of(receptacles: list[str]) -> str:
    types = {kind_of(r) for r in receptacles}
    for marker, room in ROOM_MARKERS:
        if marker in types:
            return room
    return "other"


@dataclass
class TextState:
    """The agent's notes on the game so far (JSON-able through `to_dict`)."""

    receptacles: list[str] = field(default_factory=list)
    location: str | None = None
    contents: dict[str, list[str]] = field(default_factory=dict)
    closed: set[str] = field(default_factory=set)
    opened: set[str] = field(default_factory=set)
    inventory: list[str] = field(default_factory=list)
    transformed: dict[str, str] = field(default_factory=dict)  # object -> verb done
    placed: dict[str, str] = field(default_factory=dict)  # object -> receptacle it was moved to
    lamp_used: str | None = None
    visited: list[str] = field(default_factory=list)
    examined: set[str] = field(default_factory=set)
    looked_into: set[str] = field(default_factory=set)
    found_at: dict[str, str] = field(default_factory=dict)  # object -> where it was first seen
    last_text: str = ""
    admissible: tuple[str, ...] = ()
    remember_contents: bool = True

    @property
    def room(self) -> str:
        return room_of(self.receptacles)

    @property
    def holding(self) -> str | None:
        return self.inventory[0] if self.inventory else None

    def searched(self, receptacle: str) -> bool:
        """Its inside was seen (open, or never reported closed)."""
        return receptacle in self.looked_into

    def where_seen(self, obj_type: str) -> list[tuple[str, str]]:
        """(object, receptacle) of every object of `obj_type` the agent saw and did not place."""
        out = []
        for loc, items in self.contents.items():
            for item in items:
                if kind_of(item) == obj_type and item not in self.placed and item not in self.inventory:
                    out.append((item, loc))
        return out

    def start(self, text: str, admissible: tuple[str, ...]) -> None:
        m = _SEE.search(text)
        self.receptacles = parse_items(m.group("items")) if m else []
        self.last_text, self.admissible = text, tuple(admissible)

    def update(self, command: str, text: str, admissible: tuple[str, ...], inventory: tuple[str, ...]) -> None:
        """Fold one command and what came back into the notes."""
        self.last_text, self.admissible = text, tuple(admissible)
        if m := _ARRIVE.search(text):
            self.location = m.group("loc")
            if self.location not in self.visited:
                self.visited.append(self.location)
            if not self.remember_contents:
                self.contents = {}
        elif command.startswith("go to "):
            self.location = command[len("go to "):].strip()
        if m := _CLOSED.search(text):
            self.closed.add(m.group("loc"))
        if m := _OPEN.search(text):
            self.closed.discard(m.group("loc"))
            self.opened.add(m.group("loc"))
        for m in (*_ON.finditer(text), *_IN.finditer(text)):
            loc, items = m.group("loc"), parse_items(m.group("items"))
            self.contents[loc] = items
            self.looked_into.add(loc)
            self.closed.discard(loc)
            for item in items:
                self.found_at.setdefault(item, loc)
        if command.startswith("examine "):
            self.examined.add(command[len("examine "):].strip())
        if m := _PICK.search(text):
            obj, loc = m.group("obj"), m.group("loc")
            self.contents[loc] = [i for i in self.contents.get(loc, []) if i != obj]
            self.placed.pop(obj, None)
        if m := _MOVE.search(text):
            obj, loc = m.group("obj"), m.group("loc")
            self.contents.setdefault(loc, []).append(obj)
            self.placed[obj] = loc
        if m := _TRANSFORM.search(text):
            self.transformed[m.group("obj")] = m.group("verb")
        if m := _USE.search(text):
            self.lamp_used = m.group("lamp")
        self.inventory = list(inventory)

    def to_dict(self) -> dict[str, Any]:
        return {
            "location": self.location, "room": self.room, "inventory": list(self.inventory),
            "receptacles": len(self.receptacles), "searched": sorted(self.looked_into), "closed": sorted(self.closed),
            "seen": {k: list(v) for k, v in self.contents.items() if v}, "transformed": dict(self.transformed),
            "placed": dict(self.placed), "lamp_used": self.lamp_used,
        }
