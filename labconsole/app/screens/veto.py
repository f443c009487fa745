"""Veto dialog: why is the action refused? The reason becomes safety experience."""

from __future__ import annotations

import json
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from labconsole.app.screens.dialog import Dialog
from textual.widgets import Input, Label, Static


class VetoModal(Dialog[str | None]):
    """Returns the reason (Enter) or None (Esc)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="veto.cancel", tooltip="Close without vetoing: the action still waits")]

    def __init__(self, action: dict[str, Any] | None = None) -> None:
        super().__init__()
        self.action = action

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog"):
            yield Label("Veto: why? Enter confirms, Esc cancels.", classes="dialog-title")
            if self.action is not None:
                yield Static(json.dumps(self.action), classes="dialog-detail")
            yield Input(placeholder="e.g. dose too large for a weak buffer", id="veto-reason")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(event.value.strip() or "vetoed without a reason")

    def action_cancel(self) -> None:
        self.dismiss(None)
