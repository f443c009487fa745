"""The lab-process trial backend: the console's side of a lab in a child process (the default;
lab_host.py is the other side).

:class:`LabClient` starts the child and keeps it for the console's life (the lab and the bank
stay open across trials, as in one process). One reader thread unpacks every frame the child
sends (``runtime/protocol.py``): a trial's records go to the trial's sink, the same records an
in-process trial hands over; replies to bank calls complete their waiting caller.
:class:`LabProcessTrial` is one trial, a :class:`~labconsole.runtime.handle.TrialHandle`.
"""

from __future__ import annotations

import itertools
import os
import socket
import subprocess
import sys
import tempfile
import threading
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

from agents.safety.approval import MODES, ApprovalPolicy, ApprovalRule
from labconsole.runtime import protocol as p
from labconsole.runtime.handle import Sink, pause_signal

if TYPE_CHECKING:
    from labconsole.session import RunSpec
    from memory import Experience

#: Seconds a bank call waits for the lab process before giving up.
CALL_TIMEOUT_S = 60.0


class LabProcessError(RuntimeError):
    """The lab process is gone or did not answer (the message says which)."""


class LabClient:
    """A child process that holds the lab and runs the console's trials."""

    def __init__(self) -> None:
        # A fresh interpreter (not a fork of a threaded UI process, and not multiprocessing's
        # spawn, which re-imports the caller's __main__) talking over a socket pair.
        parent_sock, child_sock = socket.socketpair()
        fd, self.log_path = tempfile.mkstemp(prefix="labconsole-lab-", suffix=".log")
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        with os.fdopen(fd, "w") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "labconsole.runtime.lab_host", str(child_sock.fileno()), self.log_path],
                pass_fds=[child_sock.fileno()], stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                env=env, start_new_session=True,  # terminal signals are the console's to handle
            )
        child_sock.close()
        self._conn = Connection(parent_sock.detach())
        self._send_lock = threading.Lock()
        self._sink: Sink | None = None
        self._done = threading.Event()
        self._calls: dict[int, tuple[threading.Event, list[Any]]] = {}
        self._ids = itertools.count(1)
        self.alive = True
        self._reader = threading.Thread(target=self._read, name="lab-process-reader", daemon=True)
        self._reader.start()

    def send(self, record: Any) -> None:
        """Send one ``protocol.TO_LAB`` record; raises LabProcessError once the child is gone."""
        frame = p.pack(record)
        with self._send_lock:
            if not self.alive:
                raise LabProcessError(f"the lab process has ended (its log: {self.log_path})")
            self._conn.send_bytes(frame)

    def _read(self) -> None:
        while True:
            try:
                record = p.unpack(self._conn.recv_bytes())
            except (EOFError, OSError):
                break
            except p.ProtocolError as exc:  # a bug on one side: say so where it shows
                record = p.TrialEnded(None, f"the lab process sent a frame the console cannot read: {exc}")
            if isinstance(record, p.BankReply):
                waiting = self._calls.pop(record.call_id, None)
                if waiting is not None:
                    waiting[1].extend([record.value, record.error])
                    waiting[0].set()
            elif isinstance(record, p.TrialClosed):
                self._done.set()
            else:
                sink = self._sink
                if sink is not None:
                    sink(record)
        self.alive = False
        self._done.set()
        for event, box in list(self._calls.values()):
            box.extend([None, f"the lab process ended (its log: {self.log_path})"])
            event.set()

    def run_trial(self, spec: RunSpec, mode: str, rules: list[ApprovalRule], speed: float | None, sink: Sink) -> None:
        """Run one trial in the child; returns when it has ended (call from a worker thread)."""
        self._done.clear()
        self._sink = sink
        self.send(p.StartTrial(spec.to_dict(), mode, [r.to_dict() for r in rules], speed))
        self._done.wait()
        if not self.alive:
            raise LabProcessError(f"the lab process ended during the trial; the end of its log ({self.log_path}):\n{self.log_tail()}")

    def log_tail(self, chars: int = 3000) -> str:
        try:
            with open(self.log_path, errors="replace") as f:
                return f.read()[-chars:]
        except OSError:
            return ""

    def call(self, method: str, *args: Any) -> Any:
        """A bank call in the child (``sql``, ``get``, ``history``); raises BankError on failure."""
        from memory import BankError

        call_id = next(self._ids)
        event, box = threading.Event(), []
        self._calls[call_id] = (event, box)
        try:
            self.send(p.BankCall(call_id, method, list(args)))
        except LabProcessError as exc:
            self._calls.pop(call_id, None)
            raise BankError(str(exc)) from None
        if not event.wait(CALL_TIMEOUT_S):
            self._calls.pop(call_id, None)
            raise BankError(f"the lab process did not answer {method} within {CALL_TIMEOUT_S:.0f} s")
        value, error = box
        if error:
            raise BankError(error)
        return value

    def close(self, timeout_s: float = 1.0) -> None:
        """Ask the child to stop the trial, close the lab and bank, and exit.

        The console does not wait long: a child still finishing its last lab action exits on
        its own (it closes the bank properly) once that action is done.
        """
        if self.alive:
            try:
                self.send(p.Stop())
                self.send(p.Close())
            except (LabProcessError, OSError):
                pass
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return  # it finishes by itself, and removes its log when it ends cleanly
        self._conn.close()
        try:
            os.unlink(self.log_path)
        except OSError:
            pass


class RemoteBank:
    """The bank held by the lab process, for the Memory screen and the console's undo: ``sql``,
    ``get``, ``history``, ``rollback``."""

    def __init__(self, client: LabClient) -> None:
        self.client = client

    def sql(self, query: str, params: Any = None) -> tuple[list[str], list[tuple]]:
        columns, rows = self.client.call("sql", query) if params is None else self.client.call("sql", query, params)
        return columns, [tuple(r) for r in rows]

    def get(self, exp_id: str) -> "Experience":
        """The live experience `exp_id`, as ``ExperienceBank.get`` returns it."""
        from memory import Experience

        return Experience.from_dict(self.client.call("get", exp_id))

    def history(self, exp_id: str) -> list[dict[str, Any]]:
        return self.client.call("history", exp_id)

    def rollback(self, event_id: int) -> dict[str, Any]:
        """Undo one bank event (``ExperienceBank.rollback``); the ROLLBACK change as a dict."""
        return self.client.call("rollback", event_id)


class LabProcessTrial:
    """One trial in the lab process, seen from the console (a TrialHandle)."""

    def __init__(self, spec: RunSpec, approval: str, speed: float | None, sink: Sink, client: LabClient, *, rules: list[ApprovalRule] | None = None) -> None:
        ApprovalPolicy(approval)  # fail here on a bad mode, as LiveTrial does
        self.spec, self.client, self.sink = spec, client, sink
        self._mode = approval
        self._rules = list(rules) if rules is not None else list(ApprovalPolicy(approval).rules)
        self._speed = speed
        self._stop = False
        self._pause = False
        self.paused = False
        self.finished = False

    # ------------------------------------------------------------------ the worker's body

    def run(self) -> None:
        def sink(record: Any) -> None:
            if isinstance(record, p.TrialEvent):
                paused = pause_signal(record.event)
                if paused is not None:
                    self.paused = paused
                    if not paused:
                        self._pause = False
            if isinstance(record, p.TrialEnded):
                self.finished = True
            self.sink(record)

        try:
            self.client.run_trial(self.spec, self._mode, self._rules, self._speed, sink)
        except Exception as exc:
            self.sink(p.TrialEnded(None, f"{type(exc).__name__}: {exc}"))
        finally:
            self.finished = True

    # ------------------------------------------------------------------ from the UI thread

    def _send(self, record: Any) -> None:
        try:
            self.client.send(record)
        except LabProcessError:
            pass  # the trial's end (with the error) is on its way

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def rules(self) -> list[ApprovalRule]:
        return list(self._rules)

    @property
    def speed(self) -> float | None:
        return self._speed

    @speed.setter
    def speed(self, value: float | None) -> None:
        self._speed = value
        self._send(p.SetSpeed(value))

    @property
    def stop_requested(self) -> bool:
        return self._stop

    @property
    def pause_requested(self) -> bool:
        return self._pause

    @property
    def can_preview(self) -> bool:
        return self.client.alive

    def resolve(self, kind: str, action: dict[str, Any] | None = None, reason: str = "") -> None:
        self._send(p.Decide(kind, action, reason))

    def answer_assistance(self, done: bool, note: str = "") -> None:
        self._send(p.AnswerAssistance(done, note))

    def preview(self, action: dict[str, Any], holding: Any, action_hash: str) -> None:
        self._send(p.RequestPreview(action, holding, action_hash))

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown approval mode {mode!r}")
        self._mode = mode
        self._send(p.SetMode(mode))

    def set_rules(self, rules: list[ApprovalRule]) -> None:
        self._rules = list(rules)
        self._send(p.SetRules([r.to_dict() for r in rules]))

    def pause(self) -> None:
        self._pause = True
        self._send(p.Pause())

    def resume(self) -> None:
        self._pause = False
        self._send(p.Resume())

    def stop(self) -> None:
        self._stop, self._pause = True, False
        self._send(p.Stop())

    def close_session_when_done(self) -> None:
        """Nothing to do here: the lab process closes its own session."""
