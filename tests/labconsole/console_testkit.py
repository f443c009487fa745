"""Helpers for the console tests: waiting on a running app, and recording the messages it posts."""

from __future__ import annotations

import asyncio
import time
from typing import Any, Callable

from textual.message import Message

from agents.goals import Goal


def ph_spec(**kw: Any) -> Any:
    """A pH 5.0 trial spec; short by default (Pilot tests stop early)."""
    from labconsole.session import RunSpec

    fields: dict[str, Any] = dict(goal=Goal(task="ph", target_ph=5.0), seed=1, max_steps=12)
    fields.update(kw)
    return RunSpec(**fields)


class Posted:
    """A ``message_hook`` that keeps every message the app handled, in order."""

    def __init__(self) -> None:
        self.messages: list[Message] = []

    def __call__(self, message: Message) -> None:
        self.messages.append(message)

    def of(self, cls: type) -> list[Any]:
        return [m for m in self.messages if isinstance(m, cls)]

    def events(self, type_: str) -> list[dict[str, Any]]:
        """Event dicts of ``type_`` from the LabEvent messages."""
        from labconsole.app.messages import LabEvent

        return [m.event for m in self.of(LabEvent) if m.event["type"] == type_]

    def index(self, message: Message) -> int:
        return next(i for i, m in enumerate(self.messages) if m is message)


#: How often the waits below look at the app, s.
POLL_S = 0.05


async def settle(pilot: Any) -> None:
    """Let the app finish what it was asked: every message its screen was sent handled, its
    workers done, and the process idle again (Textual's ``pilot.pause()`` with no delay waits
    for the screen's queues and then for the CPU to go quiet). A condition, not a fixed sleep:
    on a loaded machine a fixed 0.4 s can be too short, and on a quiet one it is mostly idle."""
    await pilot.pause()
    await pilot.app.workers.wait_for_complete()
    await pilot.pause()


async def wait_until(pilot: Any, predicate: Callable[[], Any], timeout: float = 20.0, what: str = "condition") -> Any:
    """Let the app run until ``predicate()`` is truthy; fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            await pilot.pause(0)  # messages handled and the screen drawn before the test looks (no idle wait: a lab thread may be busy)
            return value
        # A plain sleep lets the app run at its own pace; pilot.pause(0.05) would also force a
        # repaint of the whole screen 20 times a second, CPU (and the lock) the lab thread needs.
        await asyncio.sleep(POLL_S)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


async def approve_until(pilot: Any, app: Any, predicate: Callable[[], Any], timeout: float = 30.0, what: str = "condition") -> Any:
    """Like :func:`wait_until`, approving whatever the run screen asks about meanwhile."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        run = app.run_screen
        if app.screen is run and run.pending is not None:
            await pilot.press("a")
        await asyncio.sleep(POLL_S)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def screen_text(app: Any) -> str:
    """What the terminal shows now, as plain text (one line per row)."""
    return "\n".join(strip.text for strip in app.screen._compositor.render_strips())


def fully_on_screen(app: Any, widget: Any) -> bool:
    """Whether ``widget`` is drawn whole on the terminal: displayed, inside the screen, and not
    clipped by a container that scrolled it (partly) out of view."""
    from textual.errors import NoWidget

    if not widget.display:
        return False
    try:
        geometry = app.screen.find_widget(widget)
    except NoWidget:
        return False
    region = geometry.region
    if region.width == 0 or region.height == 0 or not app.screen.region.contains_region(region):
        return False
    return geometry.clip.contains_region(region)
