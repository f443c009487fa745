"""Fixtures for the ALFWorld tests: the unpacked games (skip with the reason when absent) and
a small scripted text world for the agent-only tests (no game engine)."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

import pytest


def _games_root() -> Path:
    if importlib.util.find_spec("textworld") is None or importlib.util.find_spec("alfworld") is None:
        pytest.skip("alfworld/textworld are not installed (pip install -e '.[test]'): no text-game engine")
    from sim.alfworld import AlfworldDataError, ensure_data

    try:
        return ensure_data()
    except AlfworldDataError as exc:
        pytest.skip(f"no ALFWorld games: {exc}")


@pytest.fixture(scope="session")
def games_root() -> Path:
    return _games_root()


@pytest.fixture(scope="session")
def unseen_world(games_root):
    from sim.alfworld import open_world

    world = open_world("valid_unseen", games_root)
    yield world
    world.close()


@pytest.fixture(scope="session")
def train_world(games_root):
    from sim.alfworld import open_world

    world = open_world("train", games_root)
    yield world
    world.close()


@dataclass
class View:
    text: str
    admissible: tuple[str, ...]
    inventory: tuple[str, ...] = ()
    won: bool = False
    done: bool = False


@dataclass
class ScriptedRoom:
    """A tiny kitchen that follows ALFWorld's wording: receptacles with contents, one hand,
    closed cabinets, a microwave. Goal: heat some mug and put it in coffeemachine."""

    places: dict[str, list[str]] = field(default_factory=lambda: {
        "cabinet 2": [], "cabinet 1": ["mug 1"], "countertop 1": ["apple 1", "mug 2"],
        "coffeemachine 1": [], "microwave 1": [],
    })
    closed: set[str] = field(default_factory=lambda: {"cabinet 2", "cabinet 1", "microwave 1"})
    goal: str = "heat some mug and put it in coffeemachine"
    at: str | None = None
    hand: str | None = None
    hot: set[str] = field(default_factory=set)
    steps: int = 0

    def game_ids(self) -> list[str]:
        return ["g-scripted"]

    def _listing(self, items: list[str]) -> str:
        if not items:
            return "nothing"
        names = [f"a {i}" for i in items]
        return names[0] if len(names) == 1 else ", ".join(names[:-1]) + ", and " + names[-1]

    def _admissible(self) -> tuple[str, ...]:
        out = [f"go to {p}" for p in self.places if p != self.at] + ["inventory", "look"]
        if self.at:
            if self.at in self.closed:
                out.append(f"open {self.at}")
            elif self.hand is None:
                out += [f"take {i} from {self.at}" for i in self.places[self.at]]
            if self.hand is not None and self.at not in self.closed:
                out.append(f"move {self.hand} to {self.at}")
            if self.hand is not None and self.at.startswith("microwave"):
                out.append(f"heat {self.hand} with {self.at}")
        return tuple(sorted(out))

    def _view(self, text: str) -> View:
        won = any(kind == "mug" and m in self.hot for m in self.places["coffeemachine 1"] for kind in [m.split()[0]])
        return View(text, self._admissible(), (self.hand,) if self.hand else (), won, won)

    def reset(self, gid: str) -> View:
        listing = self._listing(list(self.places))
        return self._view(f"-= Welcome to TextWorld, ALFRED! =-\n\nYou are in the middle of a room. Looking quickly around you, "
                          f"you see {listing}.\n\nYour task is to: {self.goal}.")

    def step(self, command: str) -> View:
        self.steps += 1
        if command not in self._admissible():
            return self._view("Nothing happens.")
        verb = command.split()[0]
        if verb == "go":
            self.at = command[len("go to "):]
            if self.at in self.closed:
                return self._view(f"You arrive at {self.at}. The {self.at} is closed.")
            return self._view(f"You arrive at {self.at}. On the {self.at}, you see {self._listing(self.places[self.at])}.")
        if verb == "open":
            self.closed.discard(self.at)
            return self._view(f"You open the {self.at}. The {self.at} is open. In it, you see {self._listing(self.places[self.at])}.")
        if verb == "take":
            obj = command[len("take "):].split(" from ")[0]
            self.places[self.at].remove(obj)
            self.hand = obj
            return self._view(f"You pick up the {obj} from the {self.at}.")
        if verb == "move":
            obj, self.hand = self.hand, None
            self.places[self.at].append(obj)
            return self._view(f"You move the {obj} to the {self.at}.")
        if verb == "heat":
            self.hot.add(self.hand)
            return self._view(f"You heat the {self.hand} using the {self.at}.")
        return self._view("You are in the middle of a room.")

    def close(self) -> None:
        pass


@pytest.fixture
def scripted_room() -> ScriptedRoom:
    return ScriptedRoom()
