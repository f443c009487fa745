"""Modal dialogs of the approval step: veto with a reason, edit the action as JSON."""

from __future__ import annotations

import json
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Label, Static, TextArea


class VetoModal(ModalScreen[str | None]):
    """Ask why the action is vetoed; the reason becomes safety experience."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="veto.cancel")]

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label("Veto: why? (Enter to confirm, Esc to cancel)")
            yield Input(placeholder="e.g. dose too large for a weak buffer", id="veto-reason")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(event.value.strip() or "vetoed without a reason")

    def action_cancel(self) -> None:
        self.dismiss(None)


class EditModal(ModalScreen[dict[str, Any] | None]):
    """Edit the proposed action as JSON; the edit is gated again before dispatch."""

    BINDINGS = [Binding("ctrl+s", "save", "Dispatch edit", id="edit.save"), Binding("escape", "cancel", "Cancel", id="edit.cancel")]

    def __init__(self, action: dict[str, Any]) -> None:
        super().__init__()
        self.action_json = json.dumps(action, indent=2)

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label("Edit the action (ctrl+s to submit, Esc to cancel). It is gated again.")
            yield TextArea(self.action_json, language="json", id="edit-json")
            yield Static("", id="edit-error")

    def action_save(self) -> None:
        text = self.query_one("#edit-json", TextArea).text
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            self.query_one("#edit-error", Static).update(f"not valid JSON: {exc}")
            return
        if not isinstance(value, dict):
            self.query_one("#edit-error", Static).update('an action is an object: {"action": ..., "args": {...}}')
            return
        self.dismiss(value)

    def action_cancel(self) -> None:
        self.dismiss(None)
