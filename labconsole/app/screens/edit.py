"""Edit dialog: the proposed action as JSON. The edit is a new action: the gate checks it again."""

from __future__ import annotations

import json
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from labconsole.app.screens.dialog import Dialog
from textual.widgets import Label, Static, TextArea

from agents.skills.labskill import ALL_SKILLS


def parse_action(text: str) -> dict[str, Any]:
    """The edited text as an action, or ValueError saying what to fix."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not valid JSON: {exc}") from None
    if not isinstance(value, dict) or "action" not in value:
        raise ValueError('an action is an object: {"action": "<type>", "args": {...}}')
    if not isinstance(value["action"], str):
        raise ValueError('"action" must be a string naming a skill, like "observe"')
    if not isinstance(value.get("args", {}), dict):
        raise ValueError('"args" must be an object')
    if value["action"] not in ALL_SKILLS:
        raise ValueError(f"unknown action {value['action']!r}; known: {', '.join(sorted(ALL_SKILLS))}")
    value.setdefault("args", {})
    return value


class EditModal(Dialog[dict[str, Any] | None]):
    """Returns the edited action (ctrl+s) or None (Esc)."""

    BINDINGS = [
        Binding("ctrl+s", "save", "Dispatch edit", id="edit.save", tooltip="Send the edited action; the gate checks it again first"),
        Binding("escape", "cancel", "Cancel", id="edit.cancel", tooltip="Close without editing: the action still waits"),
        Binding("f7", "select_all", "Select all", id="edit.select_all", tooltip="Select the whole action, to type a new one over it"),
    ]

    def __init__(self, action: dict[str, Any]) -> None:
        super().__init__()
        self.action_json = json.dumps(action, indent=2)

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog"):
            yield Label("Edit the action: ctrl+s sends it (the gate checks it again), Esc cancels. F7 selects all.", classes="dialog-title")
            yield TextArea(self.action_json, language="json", id="edit-json", soft_wrap=True)
            yield Static("", id="edit-error", classes="dialog-error")

    def action_save(self) -> None:
        try:
            value = parse_action(self.query_one("#edit-json", TextArea).text)
        except ValueError as exc:
            self.query_one("#edit-error", Static).update(str(exc))
            return
        self.dismiss(value)

    def action_select_all(self) -> None:
        editor = self.query_one("#edit-json", TextArea)
        editor.focus()
        editor.select_all()

    def action_cancel(self) -> None:
        self.dismiss(None)
