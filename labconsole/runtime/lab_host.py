"""The lab's side of a console whose lab runs in a child process (see lab_client.py).

The simulator and the agent are CPU-bound Python: in the console's own process a trial at 100x
takes half of the interpreter lock and every key waits for it. In a child process the trial
has a core of its own and the UI keeps the other. The child holds the one Session (lab + bank)
and runs trials in its main thread, through the same :class:`LiveTrial` the in-process mode
uses; a reader thread takes the console's commands (decisions, answers to requests for help, previews, pause, stop, mode,
rules, speed, bank reads) while a trial runs.

Every frame either way is one record of ``runtime/protocol.py``, packed to JSON bytes: the
console sends ``protocol.TO_LAB`` records, the child answers with ``protocol.TO_CONSOLE`` ones
(the trial's records, a ``BankReply`` per ``BankCall``, ``TrialClosed`` after each trial).
"""

from __future__ import annotations

import os
import queue
import sys
import threading
import traceback
from typing import Any

from agents.safety.approval import ApprovalRule
from labconsole.runtime import protocol as p
from labconsole.session import SessionCache


def rules_from_dicts(rules: list[dict[str, Any]]) -> list[ApprovalRule]:
    """Approval rules back from ``ApprovalRule.to_dict()``."""
    return [ApprovalRule(**{**r, "over": tuple(r.get("over", ()))}) for r in rules]


class LabHost:
    """Runs trials for one console; answers its commands."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self._send_lock = threading.Lock()
        self.sessions = SessionCache()
        self.trial: Any = None  # the LiveTrial running now
        self._work: queue.Queue = queue.Queue()

    def send(self, record: Any) -> None:
        frame = p.pack(record)
        with self._send_lock:
            try:
                self.conn.send_bytes(frame)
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
                self._run(job)
        finally:
            self.sessions.close()

    def _run(self, start: p.StartTrial) -> None:
        from labconsole.runtime.live import LiveTrial
        from labconsole.session import RunSpec

        try:
            trial = LiveTrial(RunSpec.from_dict(start.spec), start.mode, start.speed, self.send, session_provider=self.sessions.get, rules=rules_from_dicts(start.rules))
        except Exception as exc:  # a spec the child cannot build: say so, as the trial's end
            self.send(p.TrialEnded(None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
            self.send(p.TrialClosed())
            return
        self.trial = trial
        try:
            trial.run()  # sends TrialEnded itself, never raises
        finally:
            self.trial = None
            self.send(p.TrialClosed())

    # ------------------------------------------------------------------ reader thread: commands

    def _read(self) -> None:
        while True:
            try:
                record = p.unpack(self.conn.recv_bytes())
            except (EOFError, OSError):
                record = p.Close()  # the console went away: stop and leave
            except p.ProtocolError as exc:
                print(f"lab process: dropped a frame: {exc}", file=sys.stderr, flush=True)
                continue
            if isinstance(record, p.Close):
                if self.trial is not None:
                    self.trial.stop()
                self._work.put(None)
                return
            if isinstance(record, p.StartTrial):
                self._work.put(record)
            elif isinstance(record, p.BankCall):
                threading.Thread(target=self._call, args=(record,), daemon=True).start()
            elif isinstance(record, p.RequestPreview):
                threading.Thread(target=self._preview, args=(record,), daemon=True).start()
            else:
                self._control(record)

    def _control(self, record: Any) -> None:
        trial = self.trial
        if trial is None:
            return
        if isinstance(record, p.Decide):
            trial.resolve(record.kind, action=record.action, reason=record.reason)
        elif isinstance(record, p.AnswerAssistance):
            trial.answer_assistance(record.done, record.note)
        elif isinstance(record, p.Pause):
            trial.pause()
        elif isinstance(record, p.Resume):
            trial.resume()
        elif isinstance(record, p.Stop):
            trial.stop()
        elif isinstance(record, p.SetMode):
            trial.set_mode(record.mode)
        elif isinstance(record, p.SetRules):
            trial.set_rules(rules_from_dicts(record.rules))
        elif isinstance(record, p.SetSpeed):
            trial.speed = record.speed

    def _preview(self, record: p.RequestPreview) -> None:
        trial = self.trial
        if trial is not None:
            trial.preview(record.action, record.holding, record.action_hash)

    def _call(self, call: p.BankCall) -> None:
        try:
            bank = self.sessions.session.bank if self.sessions.session is not None else None
            if bank is None:
                raise RuntimeError("no experience bank: start the console with --memory PATH (or set $LABCONSOLE_MEMORY)")
            if call.method == "sql":
                value: Any = bank.sql(*call.args)
            elif call.method == "get":
                value = bank.get(*call.args).to_dict()
            elif call.method == "history":
                value = bank.history(*call.args)
            elif call.method == "rollback":
                value = bank.rollback(int(call.args[0])).to_dict()
            else:
                raise ValueError(f"unknown bank call {call.method!r}")
            self.send(p.BankReply(call.call_id, value, None))
        except Exception as exc:
            self.send(p.BankReply(call.call_id, None, str(exc)))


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
