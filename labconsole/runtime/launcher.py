"""Which backend runs the console's trials, and the lab and bank they keep across trials.

The run screen asks :class:`TrialLauncher` for a :class:`~labconsole.runtime.handle.TrialHandle`
per trial and never learns which backend it got:

- a script of events (``script=``): :class:`~labconsole.runtime.scripted.ScriptedTrial`;
- a given Session (tests) or ``lab_process=False``: :class:`~labconsole.runtime.live.LiveTrial`
  in a thread of this process, on one Session reused while lab and bank stay the same;
- otherwise (the default): :class:`~labconsole.runtime.lab_client.LabProcessTrial` in one child
  process started with the first trial and kept for the console's life.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from agents.safety.approval import ApprovalRule
from labconsole.runtime.handle import Sink, TrialHandle
from labconsole.session import RunSpec, Session, SessionCache

if TYPE_CHECKING:
    from agents.loop.ports import TrialBank
    from labconsole.runtime.lab_client import LabClient


class TrialLauncher:
    """Makes each trial's handle on the backend the console was started with.

    Args:
        session: A :class:`labconsole.session.Session` to run every trial on (tests); it stays
            the caller's to close.
        lab_process: Run the lab in a child process (ignored when ``session`` or ``script`` is given).
        script: Events to feed instead of running a lab.
        script_pending: ``(action, context)`` left awaiting approval after ``script``.
    """

    def __init__(self, *, session: Session | None = None, lab_process: bool = True, script: list[dict[str, Any]] | None = None,
                 script_pending: tuple[dict[str, Any], dict[str, Any]] | None = None) -> None:
        self.sessions = SessionCache(session)
        self.script, self.script_pending = script, script_pending
        # A CPU-bound trial in the console's process would take half the interpreter lock from
        # the UI: the lab gets its own process unless a session is given.
        self.lab_process = lab_process and session is None and script is None
        self.client: LabClient | None = None  # once the first trial started it
        self._shut = False

    @property
    def session(self) -> Session | None:
        """The Session trials of this process run on (None while the lab runs in its own process)."""
        return self.sessions.session

    @property
    def inline(self) -> bool:
        """True when a trial's ``run`` should be called right away rather than in a worker
        (a script: what it shows must be on screen when ``start`` returns)."""
        return self.script is not None

    def open(self, spec: RunSpec, approval: str, speed: float | None, sink: Sink, rules: list[ApprovalRule] | None = None) -> TrialHandle:
        """The handle of one trial of ``spec``; raises ValueError on a bad approval mode."""
        if self.script is not None:
            from labconsole.runtime.scripted import ScriptedTrial

            return ScriptedTrial(self.script, spec, approval, speed, sink, rules=rules, pending=self.script_pending)
        if self.lab_process:
            from labconsole.runtime.lab_client import LabProcessTrial

            return LabProcessTrial(spec, approval, speed, sink, self._lab_client(), rules=rules)
        from labconsole.runtime.live import LiveTrial

        return LiveTrial(spec, approval, speed, sink, session_provider=self.sessions.get, rules=rules)

    def _lab_client(self) -> Any:
        """The lab process (started with the first trial, kept for the console's life)."""
        from labconsole.runtime.lab_client import LabClient

        if self.client is None or not self.client.alive:
            self.client = LabClient()
        return self.client

    def bank(self, spec: RunSpec) -> TrialBank | None:
        """The experience bank the trials write to (for the Memory screen), or None: the lab
        process's (read through it) or this process's session's."""
        if self.client is not None and self.client.alive and getattr(spec, "memory", None):
            from labconsole.runtime.lab_client import RemoteBank

            return RemoteBank(self.client)
        if self.session is not None and self.session.bank is not None:
            return self.session.bank
        return None

    def shutdown(self, live: TrialHandle | None) -> None:
        """Stop ``live`` and let go of the lab and bank (the console is quitting); idempotent."""
        if self._shut:
            return
        self._shut = True
        if live is not None:
            live.stop()
        if self.sessions.owns:
            if live is not None and not live.finished:
                live.close_session_when_done()
            else:
                self.sessions.close()
        if self.client is not None:
            self.client.close()
