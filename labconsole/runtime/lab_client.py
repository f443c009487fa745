"""The console's side of a lab in a child process (the default; lab_host.py is the other side).

:class:`LabClient` starts the child and keeps it for the console's life (the lab and the bank
stay open across trials, as in one process). One reader thread receives everything the child
sends: trial messages go to the run screen as the same Textual messages an in-process trial
posts; replies to bank calls complete their waiting caller. :class:`LabProcessTrial` is one
trial, with the surface of :class:`labconsole.runtime.live.LiveTrial` the run screen uses.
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
from typing import Any, Callable

from textual.message import Message

from agents.safety.approval import MODES, ApprovalPolicy, ApprovalRule
from labconsole.app.messages import from_wire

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
        self._sink: Callable[[Message], Any] | None = None
        self._done = threading.Event()
        self._calls: dict[int, tuple[threading.Event, list[Any]]] = {}
        self._ids = itertools.count(1)
        self.alive = True
        self._reader = threading.Thread(target=self._read, name="lab-process-reader", daemon=True)
        self._reader.start()

    def send(self, *message: Any) -> None:
        with self._send_lock:
            if not self.alive:
                raise LabProcessError(f"the lab process has ended (its log: {self.log_path})")
            self._conn.send(message)

    def _read(self) -> None:
        while True:
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                break
            kind = message[0]
            if kind == "msg":
                sink = self._sink
                if sink is not None:
                    sink(from_wire(message[1], message[2]))
            elif kind == "reply":
                _, call_id, value, error = message
                waiting = self._calls.pop(call_id, None)
                if waiting is not None:
                    waiting[1].extend([value, error])
                    waiting[0].set()
            elif kind == "done":
                self._done.set()
        self.alive = False
        self._done.set()
        for event, box in list(self._calls.values()):
            box.extend([None, f"the lab process ended (its log: {self.log_path})"])
            event.set()

    def run_trial(self, spec: Any, mode: str, rules: list[ApprovalRule], speed: float | None, sink: Callable[[Message], Any]) -> None:
        """Run one trial in the child; returns when it has ended (call from a worker thread)."""
        self._done.clear()
        self._sink = sink
        self.send("trial", spec.to_dict(), mode, [r.to_dict() for r in rules], speed)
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
            self.send("call", call_id, method, args)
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
                self.send("stop")
                self.send("close")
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
    """The bank held by the lab process, for the Memory screen: ``sql``, ``get``, ``history``."""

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


class LabProcessTrial:
    """One trial in the lab process, seen from the console (the LiveTrial surface)."""

    def __init__(self, spec: Any, approval: str, speed: float | None, post: Callable[[Message], Any], client: LabClient, *, rules: list[ApprovalRule] | None = None) -> None:
        ApprovalPolicy(approval)  # fail here on a bad mode, as LiveTrial does
        self.spec, self.client, self.post = spec, client, post
        self._mode = approval
        self._rules = list(rules) if rules is not None else list(ApprovalPolicy(approval).rules)
        self._speed = speed
        self._stop = False
        self._pause = False
        self.paused = False
        self.finished = False
        self.session = None  # the lab lives in the child

    # ------------------------------------------------------------------ the worker's body

    def run(self) -> None:
        from labconsole.app.messages import LabEvent, TrialFinished

        def sink(message: Message) -> None:
            if isinstance(message, LabEvent) and message.event["type"] == "log":
                name = (message.event.get("data") or {}).get("name")
                if name == "trial.pause":
                    self.paused = True
                elif name == "trial.resume":
                    self.paused, self._pause = False, False
            if isinstance(message, TrialFinished):
                self.finished = True
            self.post(message)

        try:
            self.client.run_trial(self.spec, self._mode, self._rules, self._speed, sink)
        except Exception as exc:
            self.post(TrialFinished(None, f"{type(exc).__name__}: {exc}"))
        finally:
            self.finished = True

    # ------------------------------------------------------------------ from the UI thread

    def _send(self, *message: Any) -> None:
        try:
            self.client.send(*message)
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
        self._send("speed", value)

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
        self._send("decision", kind, action, reason)

    def preview(self, action: dict[str, Any], holding: Any, action_hash: str) -> None:
        self._send("preview", action, holding, action_hash)

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown approval mode {mode!r}")
        self._mode = mode
        self._send("mode", mode)

    def set_rules(self, rules: list[ApprovalRule]) -> None:
        self._rules = list(rules)
        self._send("rules", [r.to_dict() for r in rules])

    def pause(self) -> None:
        self._pause = True
        self._send("pause")

    def resume(self) -> None:
        self._pause = False
        self._send("resume")

    def stop(self) -> None:
        self._stop, self._pause = True, False
        self._send("stop")

    def close_session_when_done(self) -> None:
        """Nothing to do here: the lab process closes its own session."""
