"""The person at the console answers the agent's requests for help (``request_assistance``).

:class:`ConsoleAssistant` is the :class:`agents.loop.assistance.Assistant` of a console trial.
It is asked in the trial's thread: it hands the request to the console (an
``AssistanceRequest`` record through the trial's sink, the way an approval request goes) and
waits until the person answers done or cannot (:meth:`ConsoleAssistant.resolve`, from the UI
thread or the lab process's reader). Stopping the trial cancels the wait (:meth:`cancel`): the
answer is then cannot, "the trial was stopped", so a stopped trial never hangs on a person.

Which trials the person answers: those whose spec says ``assistant = "console"``
(:data:`CONSOLE`), the console's default; ``--assistant auto|never`` given to the console hands
the requests to that headless assistant instead (docs/console.md).
"""

from __future__ import annotations

import threading
from typing import Any, Callable

from agents.loop.assistance import AssistanceAnswer
from labconsole.session import CONSOLE_ASSISTANT as CONSOLE  # noqa: F401  (the name the docstring gives)

#: Who the trial's record says answered.
PERSON = "the person at the console"
STOPPED_NOTE = "the trial was stopped"


class ConsoleAssistant:
    """Asks the person at the console; blocks the trial's thread until they answer or the trial stops.

    Args:
        on_request: Called in the trial's thread with ``(request, context)`` when a request
            starts waiting (the console shows it).
    """

    name = PERSON

    def __init__(self, on_request: Callable[[dict[str, Any], dict[str, Any]], None]) -> None:
        self.on_request = on_request
        self._lock = threading.Lock()
        self._answered = threading.Event()
        self._answer: AssistanceAnswer | None = None
        self._cancelled = False
        #: The request waiting for an answer now (None: none waits).
        self.pending: dict[str, Any] | None = None
        self.asked = 0

    def answer(self, request: dict[str, Any]) -> AssistanceAnswer:
        """Done or cannot, as the person answers (cannot, "the trial was stopped", after :meth:`cancel`)."""
        with self._lock:
            if self._cancelled:
                return AssistanceAnswer(False, "the console", STOPPED_NOTE)
            self.asked += 1
            self.pending, self._answer = dict(request), None
            self._answered.clear()
        self.on_request(dict(request), {"request_no": self.asked})
        self._answered.wait()
        with self._lock:
            answer, self.pending = self._answer, None
        return answer if answer is not None else AssistanceAnswer(False, "the console", STOPPED_NOTE)

    def resolve(self, done: bool, note: str = "") -> bool:
        """The person's answer to the waiting request; False when none waits (nothing changes)."""
        with self._lock:
            if self.pending is None or self._answered.is_set():
                return False
            self._answer = AssistanceAnswer(bool(done), PERSON, note.strip())
            self._answered.set()
            return True

    def cancel(self) -> None:
        """The trial stops: a waiting request is answered cannot, and none is asked from now on."""
        with self._lock:
            self._cancelled = True
            self._answered.set()
