"""A trial cut off before its end (Ctrl-C, an error in the loop) says so: on its own stream (so
its recording carries a ``trial.interrupted`` log event, which ``recordings info`` and the
report read) and in the bank (its trials row gets ``metrics.interrupted``; ``success`` stays
NULL, it neither reached nor missed the goal)."""

from __future__ import annotations

from typing import Any

#: The ``log`` event name an interrupted trial's stream ends with.
INTERRUPTED = "trial.interrupted"


def mark_interrupted(runner: Any, bank: Any, exc: BaseException) -> str:
    """Record that ``runner``'s trial stopped on ``exc`` before its end; returns the message.

    Best effort: the process is on its way out, so a failure here is swallowed rather than
    allowed to hide ``exc``.
    """
    why = "Ctrl-C" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}".strip()
    message = f"interrupted at step {getattr(runner, 'step_no', 0)} ({why}): the trial has no end and no result"
    try:
        runner.emit("log", {"level": "error", "name": INTERRUPTED, "message": message, "reason": type(exc).__name__})
    except Exception:
        pass
    if bank is not None:
        try:
            bank.mark_trial_interrupted(runner.trial_id, message, float(runner.lab.clock()))
        except Exception:
            pass
    return message
