"""Asking the person at the bench for help: who answers a ``request_assistance`` action.

The request is gated and approved like any action; then the runner's ``Assistant`` answers it,
done or cannot. Done: the lab carries the job out (a real bench: the person did it; the
simulator does what the person would), and the answer goes back to the policy with what
changed. Cannot: nothing happens in the lab, and the policy gets a fault (``assist.cannot``) to
replan from. Either way the request, the answer and who gave it are an ``assistance`` event on
the trial's stream and a row of the trajectory, so the trial's record says that help was asked
for and who gave it.

The caller chooses who answers (``--assistant auto|never`` for headless runs, the person at
the console in the console): the runner builds none.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol


@dataclass(frozen=True)
class AssistanceAnswer:
    """Done or cannot, by whom, with what they said."""

    done: bool
    by: str
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"answer": "done" if self.done else "cannot", "by": self.by, "note": self.note}


class Assistant(Protocol):
    """Answers requests for help (one at a time, in the trial's thread)."""

    name: str

    def answer(self, request: dict[str, Any]) -> AssistanceAnswer:
        """Done or cannot for ``request`` (``{"request", "target", "reason"}``)."""
        ...


class LabAssistant:
    """Headless ``--assistant auto``: a lab assistant who does every job the bench supports.

    Answers done; the lab then carries the job out or says it cannot be done on this bench
    (``assist.unsupported``), and the answer becomes cannot.
    """

    name = "lab assistant (auto)"

    def answer(self, request: dict[str, Any]) -> AssistanceAnswer:
        return AssistanceAnswer(True, self.name, "on it")


class NoAssistant:
    """Headless ``--assistant never``: nobody at the bench."""

    name = "nobody (--assistant never)"

    def answer(self, request: dict[str, Any]) -> AssistanceAnswer:
        return AssistanceAnswer(False, self.name, "no one is at the bench to help")


ASSISTANTS = {"auto": LabAssistant, "never": NoAssistant}


def assistant_for(name: str) -> Assistant:
    """The headless assistant ``name`` (``auto`` or ``never``); raises ``ValueError`` listing them."""
    try:
        return ASSISTANTS[name]()
    except KeyError:
        raise ValueError(f"unknown assistant {name!r}; use one of: {', '.join(ASSISTANTS)}") from None
