"""The replay's timeline: where we are in the recording, and where the gate blocked or a person vetoed."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual import events
from textual.message import Message
from textual.widget import Widget


class ReplayScrubber(Widget):
    """One line: ``━`` played, ``─`` ahead, ``●`` the cursor, red ``▲`` blocks and vetoes."""

    COMPONENT_CLASSES = {"scrubber--played", "scrubber--ahead", "scrubber--cursor", "scrubber--mark"}
    DEFAULT_CSS = """
    ReplayScrubber { height: 1; padding: 0 1; }
    ReplayScrubber > .scrubber--played { color: $primary; }
    ReplayScrubber > .scrubber--ahead { color: $text-muted; }
    ReplayScrubber > .scrubber--cursor { color: $accent; text-style: bold; }
    ReplayScrubber > .scrubber--mark { color: $error; text-style: bold; }
    """
    can_focus = True

    class Seek(Message):
        """The user clicked the timeline at ``fraction`` (0..1)."""

        def __init__(self, fraction: float) -> None:
            super().__init__()
            self.fraction = fraction

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.total = 0
        self.cursor = 0
        self.marks: list[int] = []

    def set_events(self, total: int, marks: list[int]) -> None:
        self.total, self.marks = total, marks
        self.refresh()

    def set_cursor(self, cursor: int) -> None:
        self.cursor = cursor
        self.refresh()

    def render(self) -> Text:
        width = max(1, self.content_size.width)
        if self.total <= 0:
            return Text("loading...")
        pos = min(width - 1, int(self.cursor / max(1, self.total - 1) * (width - 1)))
        marked = {min(width - 1, int(m / max(1, self.total - 1) * (width - 1))) for m in self.marks}
        text = Text(no_wrap=True)
        for col in range(width):
            if col == pos:
                text.append("●", self.get_component_rich_style("scrubber--cursor"))
            elif col in marked:
                text.append("▲", self.get_component_rich_style("scrubber--mark"))
            elif col < pos:
                text.append("━", self.get_component_rich_style("scrubber--played"))
            else:
                text.append("─", self.get_component_rich_style("scrubber--ahead"))
        return text

    def on_click(self, event: events.Click) -> None:
        width = max(1, self.content_size.width)
        self.post_message(self.Seek(max(0.0, min(1.0, (event.x - 1) / max(1, width - 1)))))
