"""The surface of one running trial, whichever backend runs it.

Three backends implement :class:`TrialHandle`, each in its own module:

- ``live.LiveTrial``: the lab in a thread of this process (``lab_process = false``, tests);
- ``lab_client.LabProcessTrial``: the lab in a child process (the console's default);
- ``scripted.ScriptedTrial``: a fixed list of events instead of a lab (snapshot tests, demos).

A backend reports through a :data:`Sink` that takes the records of ``runtime/protocol.py``;
everything a person decides comes back through the handle's methods. ``launcher.py`` picks the
backend; the console only ever sees this surface.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol

from agents.safety.approval import ApprovalRule

#: Where a trial delivers its records (``protocol.TO_CONSOLE``); called from the trial's thread.
Sink = Callable[[Any], Any]


class TrialHandle(Protocol):
    """One trial seen from the console. ``run`` is the worker's body; the rest is called from
    the UI thread while it runs."""

    #: True once the trial has ended (its :class:`~labconsole.runtime.protocol.TrialEnded` sent).
    finished: bool
    #: True while the trial waits at a pause (it said ``trial.pause`` on its stream).
    paused: bool

    def run(self) -> None:
        """Run the trial to its end; never raises (an error ends it with ``TrialEnded.error``)."""

    @property
    def mode(self) -> str:
        """The approval mode in force: ``always``, ``risky`` or ``never``."""

    @property
    def rules(self) -> list[ApprovalRule]:
        """The approval rules in force (a copy)."""

    @property
    def speed(self) -> float | None:
        """Lab seconds per wall second (None: as fast as possible); settable."""

    @speed.setter
    def speed(self, value: float | None) -> None: ...

    @property
    def stop_requested(self) -> bool: ...

    @property
    def pause_requested(self) -> bool: ...

    @property
    def can_preview(self) -> bool:
        """Whether :meth:`preview` can run (a live lab holds the trial)."""

    def resolve(self, kind: str, action: dict[str, Any] | None = None, reason: str = "") -> None:
        """Hand a person's decision (``approve``, ``veto``, ``edit``) to the waiting trial."""

    def answer_assistance(self, done: bool, note: str = "") -> None:
        """Hand the person's answer to the waiting request for help: done, or cannot with ``note``."""

    def preview(self, action: dict[str, Any], holding: Any, action_hash: str) -> None:
        """Run ``action`` on a copy of the lab; the sink gets a ``PreviewResult``."""

    def set_mode(self, mode: str) -> None: ...

    def set_rules(self, rules: list[ApprovalRule]) -> None: ...

    def pause(self) -> None:
        """Pause at the next checkpoint."""

    def resume(self) -> None: ...

    def stop(self) -> None:
        """Stop now: no further action is dispatched; a pending request (approval or help) is cancelled."""

    def close_session_when_done(self) -> None:
        """The console is quitting: close the lab and bank once the trial has stopped."""


def pause_signal(event: dict[str, Any]) -> bool | None:
    """True for the stream's ``trial.pause`` log event, False for ``trial.resume``, else None."""
    if event.get("type") != "log":
        return None
    name = (event.get("data") or {}).get("name")
    return True if name == "trial.pause" else False if name == "trial.resume" else None


def trial_state(live: TrialHandle | None, *, error: str | None = None, ended: bool = False, waiting: bool = False) -> str:
    """What the status bar says the trial is doing: ``RUNNING``, ``WAITING FOR YOU``, ``PAUSED``...

    Args:
        live: The trial's handle (None: no trial yet).
        error: The error the trial ended with, if any.
        ended: Its result has arrived.
        waiting: An action waits for a person's decision, or a request for help for their answer.
    """
    if live is None:
        return "NO TRIAL"
    if error:
        return "ERROR"
    if live.finished or ended:
        return "STOPPED" if live.stop_requested else "FINISHED"
    if waiting:
        # A pause asked for while an action waits takes effect after it: say both.
        return "WAITING FOR YOU, THEN PAUSING" if live.pause_requested else "WAITING FOR YOU"
    if live.paused:
        return "PAUSED"
    if live.pause_requested:
        return "PAUSING AT NEXT CHECKPOINT"
    if live.stop_requested:
        return "STOPPING"
    return "RUNNING"
