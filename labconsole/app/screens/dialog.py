"""Base of the console's modal dialogs."""

from __future__ import annotations

from typing import TypeVar

from textual.screen import ModalScreen
from textual.widgets import Input, TextArea

R = TypeVar("R")


class Dialog(ModalScreen[R]):
    """A modal that follows the app's ``cursor_blink`` (snapshot tests turn blinking off)."""

    def on_mount(self) -> None:
        blink = getattr(self.app, "cursor_blink", True)
        for widget in self.query("Input, TextArea"):
            if isinstance(widget, (Input, TextArea)):
                widget.cursor_blink = blink
