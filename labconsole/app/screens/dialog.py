"""Base of the console's modal dialogs, and the parts they share.

Every dialog is a ``.dialog`` box: a title, a body that scrolls when the terminal is short,
and a foot docked at its bottom (:func:`dialog_foot`) with a notice line, the error line and
the buttons, so what went wrong and what to press next stay in view on any terminal
(global.tcss). On a short terminal the buttons are drawn one row high.
"""

from __future__ import annotations

from typing import Iterable, TypeVar

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widget import Widget
from textual.widgets import Button, Input, Static, TextArea

from labconsole.app.widgets.key_footer import SHORT_HEIGHT

R = TypeVar("R")


def dialog_foot(error_id: str, buttons: Iterable[Button]) -> ComposeResult:
    """The docked foot of a dialog: notice line, error line (``error_id``), buttons."""
    with Vertical(classes="dialog-foot"):
        yield Static("", classes="dialog-notice")
        yield Static("", id=error_id, classes="dialog-error")
        with Horizontal(classes="dialog-buttons"):
            yield from buttons


class Dialog(ModalScreen[R]):
    """A modal that follows the app's ``cursor_blink`` (snapshot tests turn blinking off), draws
    its buttons compact on a short terminal and shows the console's notices in its foot."""

    def on_mount(self) -> None:
        blink = getattr(self.app, "cursor_blink", True)
        for widget in self.query("Input, TextArea"):
            if isinstance(widget, (Input, TextArea)):
                widget.cursor_blink = blink
        self._fit_buttons()

    def on_resize(self) -> None:
        self._fit_buttons()

    def _fit_buttons(self) -> None:
        compact = self.app.size.height < SHORT_HEIGHT
        for button in self.query(Button):
            button.compact = compact

    def show_notice(self, text: str) -> bool:
        """Show a notice in the dialog's foot (instead of a toast over it); False: no foot."""
        lines = self.query(".dialog-notice")
        if not lines:
            return False
        lines.first(Static).update(text)
        return True

    def show_error(self, error_id: str, text: str, field: Widget | None = None) -> None:
        """Say what is wrong in the foot and, when one field is to blame, mark it and focus it."""
        for widget in self.query(".-invalid"):
            widget.remove_class("-invalid")
        self.query_one(f"#{error_id}", Static).update(text)
        if field is not None:
            field.add_class("-invalid")
            field.focus()
