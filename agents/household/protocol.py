"""The text-world protocol the agent owns (as `agents.lab_interface.LabInterface` is for benches).

A world hands the agent what a player sees after each command, nothing else: the observation
text, the inventory it infers, the admissible commands, and whether the task is won. Games are
named by opaque ids. `sim.alfworld.AlfworldWorld` satisfies it structurally.
"""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable


@runtime_checkable
class TextView(Protocol):
    text: str
    admissible: Sequence[str]
    inventory: Sequence[str]
    won: bool
    done: bool


@runtime_checkable
class TextWorld(Protocol):
    def game_ids(self) -> list[str]: ...

    def reset(self, gid: str) -> TextView: ...

    def step(self, command: str) -> TextView: ...

    def close(self) -> None: ...
