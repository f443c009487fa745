"""A question with a few answers (undo a trial's memory changes? merge the scratch bank?)."""

from __future__ import annotations

from typing import Sequence

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical, VerticalScroll
from textual.widgets import Button, Label, Static

from labconsole.app.screens.dialog import Dialog, dialog_foot


class ConfirmScreen(Dialog[str | None]):
    """Returns the id of the answer chosen, or None (Esc).

    Args:
        title: The question.
        body: What the answers would do, in full (it scrolls).
        answers: ``(id, label, variant)``, the first one focused.
    """

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="confirm.cancel", tooltip="Close without choosing: nothing is done")]

    def __init__(self, title: str, body: str, answers: Sequence[tuple[str, str, str]]) -> None:
        super().__init__()
        self.title_text, self.body, self.answers = title, body, list(answers)

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog", id="confirm"):
            yield Label(self.title_text, classes="dialog-title")
            with VerticalScroll(classes="dialog-body"):
                yield Static(self.body, id="confirm-body")
            yield from dialog_foot("confirm-error", [Button(label, variant=variant, id=f"confirm-{aid}") for aid, label, variant in self.answers])  # type: ignore[arg-type]

    def on_mount(self) -> None:
        super().on_mount()
        self.query_one(f"#confirm-{self.answers[0][0]}", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss((event.button.id or "").removeprefix("confirm-") or None)

    def action_cancel(self) -> None:
        self.dismiss(None)
