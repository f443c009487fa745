"""Veto dialog: why is the action refused? The reason is required: it reaches the Operator as the
veto's block (it replans from it) and the Strategist keeps it as safety experience."""

from __future__ import annotations

from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.widgets import Button, Input, Label, Static

from labconsole.app.screens.dialog import Dialog, dialog_foot

#: A reason shorter than this many letters, or of one word, says nothing the agent can use.
MIN_REASON_LETTERS = 8


def reason_problem(reason: str) -> str | None:
    """Why ``reason`` will not do as a veto's reason (None: it will)."""
    text = reason.strip()
    letters = sum(c.isalpha() for c in text)
    if not text:
        return "say why: the reason is what the agent replans from, and it is kept as safety experience"
    if letters < MIN_REASON_LETTERS or len(text.split()) < 2:
        return f"{text!r} says too little: name what is wrong (\"dose too large for a weak buffer\", \"probe is dirty\")"
    return None


class VetoModal(Dialog[str | None]):
    """Returns the reason (Enter or Veto) or None (Esc, Cancel)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="veto.cancel", tooltip="Close without vetoing: the action still waits")]

    def __init__(self, action: dict[str, Any] | None = None) -> None:
        super().__init__()
        self.action = action

    def compose(self) -> ComposeResult:
        from labconsole.event_text import action_text

        with Vertical(classes="dialog", id="veto"):
            yield Label("Veto: why? Enter confirms, Esc cancels. The agent replans from your reason; it is kept as safety experience.", classes="dialog-title")
            if self.action is not None:
                yield Static(action_text(self.action), classes="dialog-detail")
            yield Input(placeholder="e.g. dose too large for a weak buffer", id="veto-reason")
            yield from dialog_foot("veto-error", [Button("Veto", variant="error", id="veto-confirm"), Button("Cancel", id="veto-cancel")])

    def _confirm(self) -> None:
        reason = self.query_one("#veto-reason", Input).value.strip()
        problem = reason_problem(reason)
        if problem is not None:
            self.show_error("veto-error", f"Not vetoed yet: {problem}", self.query_one("#veto-reason", Input))
            return
        self.dismiss(reason)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self._confirm()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "veto-confirm":
            self._confirm()
        else:
            self.dismiss(None)

    def action_cancel(self) -> None:
        self.dismiss(None)
