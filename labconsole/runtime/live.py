"""The in-process trial backend: one trial in a thread of this process (approver, control, pacing).

No Textual here. The trial runs in a worker thread (``run``); everything it wants to show goes
to ``sink`` as the records of ``runtime/protocol.py``, and everything a person decides comes
back through the approver and the trial control. The lab process (``lab_host.py``) runs its
trials through this same class, with a sink that packs the records into frames.
"""

from __future__ import annotations

import threading
import time
import traceback
from typing import TYPE_CHECKING, Any, Callable

from agents.safety.approval import ApprovalPolicy, ApprovalRule, InteractiveApprover, evaluate_rules
from agents.loop.trial import TrialControl
from labconsole.runtime.assistance import CONSOLE, ConsoleAssistant
from labconsole.runtime.handle import Sink, pause_signal
from labconsole.runtime.pacing import LabPacer
from labconsole.runtime.preview import clone_lab, predict
from labconsole.runtime.protocol import ApprovalRequest, AssistanceRequest, PreviewResult, SeriesUpdate, TrialEnded, TrialEvent
from labconsole.runtime.series import SensorSeries
from labconsole.runtime.thumbnail import thumbnail_record

#: Wall seconds between two series updates while readings stream in.
SERIES_EVERY_S = 0.25

if TYPE_CHECKING:
    from labconsole.session import RunSpec, Session


class LiveTrial:
    """One trial on a lab in this process (a :class:`~labconsole.runtime.handle.TrialHandle`).

    Args:
        spec: What to run (:class:`labconsole.session.RunSpec`).
        approval: Approval mode, ``always``, ``risky`` or ``never``.
        speed: Lab seconds per wall second (None: as fast as possible).
        sink: Takes the trial's records (``protocol.TO_CONSOLE``); called from the trial's thread.
        session_provider: Gives the :class:`labconsole.session.Session` for ``spec``; called in
            the trial's thread (a new one is made and closed when None).
        rules: Approval rules to start with (kept across trials of one console).
    """

    def __init__(self, spec: RunSpec, approval: str, speed: float | None, sink: Sink, *, session_provider: Callable[[RunSpec], Session] | None = None, rules: list[ApprovalRule] | None = None) -> None:
        self.spec = spec
        policy = ApprovalPolicy(approval)
        if rules is not None:
            policy.rules = list(rules)
        self.approver = InteractiveApprover(policy)
        self.approver.on_request = self._on_request
        self.control = TrialControl()
        # The person at the console answers requests for help unless the spec names a headless
        # assistant (``--assistant auto|never`` given to the console).
        self.assistant = ConsoleAssistant(self._on_assistance) if spec.assistant == CONSOLE else None
        self._step = 0
        self.pacer = LabPacer(speed, interrupt=self.control.stop)
        self.series = SensorSeries()
        self.sink = sink
        self.session_provider = session_provider
        self.session: Session | None = None
        self._close_session = session_provider is None
        self._done_lock = threading.Lock()
        # Held while the preview copies the lab: the trial must not move it meanwhile.
        self.lab_lock = threading.Lock()
        self.paused = False  # the trial reported it is waiting at a pause
        self.finished = False
        self._series_news, self._series_sent = False, 0.0

    # ------------------------------------------------------------------ in the trial's thread

    def run(self) -> None:
        """Run the trial to its end (the worker's body); never raises."""
        from labconsole.session import Session, run_trial

        try:
            s = self.spec
            self.session = self.session_provider(s) if self.session_provider else Session.open(s)
            result = run_trial(self.session, self.spec, approver=self.approver, subscribers=[self._on_event], control=self.control,
                               assistant=self.assistant)
            self.sink(TrialEnded(result.to_dict()))
        except Exception as exc:  # shown in the UI, not swallowed
            self.sink(TrialEnded(None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
        finally:
            with self._done_lock:
                self.finished = True
                if self.session is not None:
                    # The renderer's EGL context belongs to this thread: free it here (the lab
                    # stays usable; the next trial's thread makes its own).
                    self.session.lab.close()
                    if self._close_session:
                        self.session.close()

    def close_session_when_done(self) -> None:
        """Close the session once the trial has stopped (now, if it has): the app is quitting."""
        with self._done_lock:
            if self.finished:
                if self.session is not None:
                    self.session.close()
            else:
                self._close_session = True

    def _on_event(self, event: dict[str, Any]) -> None:
        t = event["type"]
        self._step = event.get("step", self._step)
        self.pacer.wait_for(float(event["t_lab"]))
        if self.series.observe(event):
            self._series_news = True
        # Readings come at the instruments' rate (10 Hz of lab time): the series goes out at
        # most every SERIES_EVERY_S of wall time, and with the next event that is not a reading.
        now = time.monotonic()
        if self._series_news and (t != "sensor" or now - self._series_sent >= SERIES_EVERY_S):
            self._series_news, self._series_sent = False, now
            self.sink(SeriesUpdate(self.series.snapshot().points, float(event["t_lab"])))
        if t == "sensor":
            return  # drawn from the series only
        if t == "camera":
            # Decoding the JPEG costs milliseconds: do it here, not on the UI thread.
            self.sink(thumbnail_record(event))
            return
        paused = pause_signal(event)
        if paused is not None:
            self.paused = paused
        self.sink(TrialEvent(event))

    def _on_request(self, action: dict[str, Any], context: dict[str, Any]) -> None:
        self.sink(ApprovalRequest(action, {k: v for k, v in context.items() if k != "state"}))

    def _on_assistance(self, request: dict[str, Any], context: dict[str, Any]) -> None:
        self.sink(AssistanceRequest(request, {**context, "step": self._step}))

    # ------------------------------------------------------------------ from the UI thread

    @property
    def pending(self) -> dict[str, Any] | None:
        return self.approver.pending

    @property
    def mode(self) -> str:
        return self.approver.policy.mode

    @property
    def rules(self) -> list[ApprovalRule]:
        return list(self.approver.policy.rules)

    @property
    def speed(self) -> float | None:
        return self.pacer.speed

    @speed.setter
    def speed(self, value: float | None) -> None:
        self.pacer.speed = value

    @property
    def stop_requested(self) -> bool:
        return self.control.stop.is_set()

    @property
    def pause_requested(self) -> bool:
        return self.control.pause_at_checkpoint.is_set()

    @property
    def can_preview(self) -> bool:
        return self.session is not None

    def resolve(self, kind: str, action: dict[str, Any] | None = None, reason: str = "") -> None:
        """Hand a person's decision to the waiting trial (waits for a preview's copy to finish)."""
        with self.lab_lock:
            self.approver.resolve(kind, action=action, reason=reason)

    @property
    def assistance_pending(self) -> dict[str, Any] | None:
        """The request for help waiting for the person now (None: none)."""
        return self.assistant.pending if self.assistant is not None else None

    def answer_assistance(self, done: bool, note: str = "") -> None:
        """Hand the person's answer (done, or cannot with ``note``) to the waiting request for help."""
        if self.assistant is not None:
            self.assistant.resolve(done, note)

    def preview(self, action: dict[str, Any], holding: Any, action_hash: str) -> None:
        """Run ``action`` on a copy of the lab; the sink gets a :class:`PreviewResult` (a worker's body)."""
        with self.lab_lock:
            if self.session is None or self.approver.pending is None:
                return
            copy = clone_lab(self.session.lab)
        self.sink(PreviewResult(action_hash, predict(copy, action, holding)))

    def set_mode(self, mode: str) -> None:
        self.approver.policy.mode = mode

    def set_rules(self, rules: list[ApprovalRule]) -> None:
        # Replace the list, never mutate it: the trial's thread may be iterating the old one.
        self.approver.policy.rules = list(rules)

    def pause(self) -> None:
        self.control.pause_at_checkpoint.set()

    def resume(self) -> None:
        self.control.pause_at_checkpoint.clear()
        if self.paused:
            self.control.resume.set()

    def stop(self) -> None:
        """Stop now: no further action is dispatched; a pending request (approval or help) is cancelled."""
        self.control.stop.set()
        self.approver.cancelled = True
        if self.assistant is not None:
            self.assistant.cancel()
        self.control.pause_at_checkpoint.clear()


def suggest_rule(action: dict[str, Any], rules: list[ApprovalRule], n: int) -> ApprovalRule:
    """The rule "approve actions like this" proposes for ``action``.

    It allows the same action type with its amount (``mass_g``, then ``duration_s``, then any
    numeric argument) at most this action's, and takes precedence over the ask rules that sent
    this action to a person.
    """
    args = action.get("args") or {}
    numeric = [k for k, v in args.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    arg = next((k for k in ("mass_g", "duration_s") if k in numeric), numeric[0] if numeric else None)
    asks = [r.id for r in rules if r.effect == "ask" and r.matches(action)]
    strictest = evaluate_rules(action, rules)
    if strictest is not None and strictest.effect == "ask" and strictest.id not in asks:
        asks.append(strictest.id)
    return ApprovalRule(
        id=f"like-{n}",
        effect="allow",
        action=str(action.get("action", "*")),
        arg=arg,
        max_value=float(args[arg]) if arg is not None else None,
        note=f"approved like {action.get('action')} {args.get(arg) if arg else ''}".rstrip(),
        over=tuple(asks),
    )
