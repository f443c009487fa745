"""A RichLog that keeps what it was given and wraps it again when its width changes.

RichLog wraps a line once, at the width it has when the line is written (``min_width`` while the
log is hidden or not laid out yet), so a pane that narrows, widens or comes back into view would
keep lines cut for another width. The Events and Gate panes keep their entries and rewrite them.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Generic, TypeVar

from textual.events import Resize
from textual.widgets import RichLog

E = TypeVar("E")


class ReflowLog(RichLog, Generic[E]):
    """Subclasses implement :meth:`render_entry` (one entry -> what to write)."""

    def __init__(self, *, max_lines: int = 2000, **kw: Any) -> None:
        super().__init__(wrap=True, markup=False, max_lines=max_lines, **kw)
        self._entries: deque[E] = deque(maxlen=max_lines)
        self._wrapped_at = 0

    def entry(self, e: E) -> None:
        self._entries.append(e)
        self.write(self.render_entry(e))

    def render_entry(self, e: E) -> Any:
        raise NotImplementedError

    def replace_all(self, entries: list[E]) -> None:
        self.clear()
        self._entries.clear()
        for e in entries:
            self.entry(e)

    def on_resize(self, event: Resize) -> None:
        width = self.scrollable_content_region.width
        if width and width != self._wrapped_at:
            self._wrapped_at = width
            entries = list(self._entries)
            self.clear()
            for e in entries:
                self.write(self.render_entry(e))
