"""The lab's side of a console whose lab runs in a child process (see lab_client.py).

The simulator and the agent are CPU-bound Python: in the console's own process a trial at 100x
takes half of the interpreter lock and every key waits for it. In a child process the trial
has a core of its own and the UI keeps the other. The child holds the one Session (lab + bank)
and runs trials in its main thread, through the same :class:`LiveTrial` the in-process mode
uses; a reader thread takes the console's commands (decisions, previews, pause, stop, mode,
rules, speed, SQL) while a trial runs.

Wire protocol (tuples over a ``multiprocessing`` connection):

- console -> lab: ``("trial", spec_dict, mode, rules, speed)``, ``("decision", kind, action,
  reason)``, ``("preview", action, holding, hash)``, ``("pause",)``, ``("resume",)``,
  ``("stop",)``, ``("mode", mode)``, ``("rules", rules)``, ``("speed", speed)``,
  ``("call", id, method, args)`` (bank ``sql``/``get``/``history``), ``("close",)``.
- lab -> console: ``("msg", kind, args)`` (a message, :func:`messages.to_wire`),
  ``("reply", id, value, error)``, ``("done",)`` after each trial.
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import traceback
from dataclasses import asdict
from typing import Any

from agents.safety.approval import ApprovalRule
from agents.goals import Goal


def spec_from_dict(d: dict[str, Any]) -> Any:
    """A RunSpec back from ``RunSpec.to_dict()``."""
    from labconsole.session import RunSpec

    fields = dict(d)
    fields["goal"] = Goal(**fields["goal"])
    return RunSpec(**fields)


def rules_from_dicts(rules: list[dict[str, Any]]) -> list[ApprovalRule]:
    return [ApprovalRule(**{**r, "over": tuple(r.get("over", ()))}) for r in rules]


class LabHost:
    """Runs trials for one console; answers its commands."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self._send_lock = threading.Lock()
        self.session: Any = None
        self._key: tuple[Any, ...] | None = None
        self.trial: Any = None  # the LiveTrial running now
        self._work: queue.Queue = queue.Queue()

    def send(self, *message: Any) -> None:
        with self._send_lock:
            try:
                self.conn.send(message)
            except (OSError, EOFError, BrokenPipeError):
                pass  # the console is gone; the reader will see it and stop us

    # ------------------------------------------------------------------ main thread: trials

    def serve(self) -> None:
        reader = threading.Thread(target=self._read, name="console-commands", daemon=True)
        reader.start()
        try:
            while True:
                job = self._work.get()
                if job is None:
                    break
                self._run(*job)
        finally:
            if self.session is not None:
                self.session.close()

    def session_for(self, spec: Any) -> Any:
        from labconsole.session import Session

        key = (spec.lab_id, spec.profile_seed, spec.memory)
        if self.session is not None and self._key == key:
            return self.session
        if self.session is not None:
            self.session.close()
        self.session, self._key = Session(lab_id=spec.lab_id, profile_seed=spec.profile_seed, memory=spec.memory), key
        return self.session

    def _run(self, spec_dict: dict[str, Any], mode: str, rules: list[dict[str, Any]], speed: float | None) -> None:
        from labconsole.runtime.live import LiveTrial
        from labconsole.app.messages import TrialFinished, to_wire

        def post(message: Any) -> None:
            self.send("msg", *to_wire(message))

        try:
            trial = LiveTrial(spec_from_dict(spec_dict), mode, speed, post, session_provider=self.session_for, rules=rules_from_dicts(rules))
        except Exception as exc:  # a spec the child cannot build: say so, as the trial's end
            post(TrialFinished(None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
            self.send("done")
            return
        self.trial = trial
        try:
            trial.run()  # posts TrialFinished itself, never raises
        finally:
            self.trial = None
            self.send("done")

    # ------------------------------------------------------------------ reader thread: commands

    def _read(self) -> None:
        while True:
            try:
                message = self.conn.recv()
            except (EOFError, OSError):
                message = ("close",)  # the console went away: stop and leave
            kind, args = message[0], message[1:]
            if kind == "close":
                if self.trial is not None:
                    self.trial.stop()
                self._work.put(None)
                return
            if kind == "trial":
                self._work.put(args)
            elif kind == "call":
                threading.Thread(target=self._call, args=args, daemon=True).start()
            elif kind == "preview":
                threading.Thread(target=self._preview, args=args, daemon=True).start()
            else:
                self._control(kind, args)

    def _control(self, kind: str, args: tuple[Any, ...]) -> None:
        trial = self.trial
        if trial is None:
            return
        if kind == "decision":
            trial.resolve(*args)
        elif kind == "pause":
            trial.pause()
        elif kind == "resume":
            trial.resume()
        elif kind == "stop":
            trial.stop()
        elif kind == "mode":
            trial.set_mode(args[0])
        elif kind == "rules":
            trial.set_rules(rules_from_dicts(args[0]))
        elif kind == "speed":
            trial.speed = args[0]

    def _preview(self, action: dict[str, Any], holding: Any, action_hash: str) -> None:
        trial = self.trial
        if trial is not None:
            trial.preview(action, holding, action_hash)

    def _call(self, call_id: int, method: str, args: tuple[Any, ...]) -> None:
        try:
            bank = self.session.bank if self.session is not None else None
            if bank is None:
                raise RuntimeError("no experience bank: start the console with --memory PATH (or set $LABCONSOLE_MEMORY)")
            if method == "sql":
                value: Any = bank.sql(*args)
            elif method == "get":
                value = asdict(bank.get(*args))
            elif method == "history":
                value = bank.history(*args)
            else:
                raise ValueError(f"unknown bank call {method!r}")
            self.send("reply", call_id, value, None)
        except Exception as exc:
            self.send("reply", call_id, None, str(exc))


def main(argv: list[str] | None = None) -> None:
    """``python -m labconsole.runtime.lab_host FD [LOG]``: serve the console on socket ``FD``.

    The console starts this with stdout and stderr on a log file: nothing the lab prints may
    reach the terminal the console draws on.
    """
    from multiprocessing.connection import Connection

    argv = sys.argv[1:] if argv is None else argv
    os.environ.setdefault("MUJOCO_GL", "egl")
    LabHost(Connection(int(argv[0]))).serve()
    if len(argv) > 1:  # a clean end: the log has nothing anyone needs
        try:
            os.unlink(argv[1])
        except OSError:
            pass


if __name__ == "__main__":
    main()
