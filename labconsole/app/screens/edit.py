"""Edit dialog: the proposed action as JSON. The edit is a new action: the gate checks it again."""

from __future__ import annotations

import json
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical, VerticalScroll
from textual.widgets import Button, Label, Static, TextArea

from agents.skills.labskill import ALL_SKILLS
from labconsole.app.screens.dialog import Dialog, dialog_foot
from labconsole.app.widgets.proposal import rounded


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
        Binding("f5", "preview_edit", "Preview edit", id="edit.preview", tooltip="Run the edited action on a copy of the lab and show what it would do"),
    ]

    def __init__(self, action: dict[str, Any]) -> None:
        super().__init__()
        # Floats as a person would type them (6.925, not 6.925000000000001); sent unchanged,
        # the proposal itself goes back, not its rounded copy.
        self.action_json = json.dumps(rounded(action), indent=2)
        self.proposed = action
        self.warning: str | None = None  # the chemistry model's flag on the edit (edit_check)
        self._warned_for: str | None = None  # the text a flagged edit was confirmed for
        self.preview_hash: str | None = None

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog", id="edit"):
            yield Label("Edit the action: ctrl+s sends it (the gate checks it again), Esc cancels. F7 selects all, F5 previews the edit.", classes="dialog-title")
            yield TextArea(self.action_json, language="json", id="edit-json", soft_wrap=True)
            with VerticalScroll(classes="dialog-body", id="edit-notes"):
                yield Static("", id="edit-check", classes="dialog-error")
                yield Static("", id="edit-preview")
            yield from dialog_foot("edit-error", [Button("Send", variant="primary", id="edit-send"), Button("Preview", id="edit-preview-button"),
                                                  Button("Cancel", id="edit-cancel")])

    def _trial_context(self) -> tuple[Any, Any]:
        run = getattr(self.app, "run_screen", None)
        model = getattr(run, "model", None)
        return (getattr(model, "state", None), ((getattr(model, "start", None) or {}).get("goal")))

    def on_text_area_changed(self, event: TextArea.Changed) -> None:
        from labconsole.app.edit_check import edit_warning

        try:
            value = parse_action(event.text_area.text)
        except ValueError:
            return
        state, goal = self._trial_context()
        self.warning = edit_warning(self.proposed, value, state, goal)
        self.query_one("#edit-check", Static).update(f"check: {self.warning}" if self.warning else "")

    def action_save(self) -> None:
        text = self.query_one("#edit-json", TextArea).text
        try:
            value = parse_action(text)
        except ValueError as exc:
            self.query_one("#edit-error", Static).update(str(exc))
            return
        if self.warning and self._warned_for != text:
            # Flagged before it is sent: a second ctrl+s sends it anyway.
            self._warned_for = text
            self.query_one("#edit-error", Static).update("this edit is flagged above: ctrl+s again sends it anyway, Esc cancels")
            return
        self.dismiss(self.proposed if value == rounded(self.proposed) else value)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "edit-send":
            self.action_save()
        elif event.button.id == "edit-preview-button":
            self.action_preview_edit()
        else:
            self.dismiss(None)

    def action_preview_edit(self) -> None:
        from agents.safety.approval import action_hash

        try:
            value = parse_action(self.query_one("#edit-json", TextArea).text)
        except ValueError as exc:
            self.query_one("#edit-error", Static).update(str(exc))
            return
        run = getattr(self.app, "run_screen", None)
        if run is None or run.preview_edit(value) is None:
            self.query_one("#edit-preview", Static).update("preview needs the live lab")
            return
        self.preview_hash = action_hash(value)
        self.query_one("#edit-preview", Static).update("preview: running the edited action on a copy of the lab...")

    def show_prediction(self, prediction: Any) -> None:
        """The preview of the edited action (from the run screen's PreviewReady)."""
        lines = ["predicted on a copy of the lab:"] + [f"  {label}: {value}" for label, value in prediction.lines()]
        self.query_one("#edit-preview", Static).update("\n".join(lines))

    def action_select_all(self) -> None:
        editor = self.query_one("#edit-json", TextArea)
        editor.focus()
        editor.select_all()

    def action_cancel(self) -> None:
        self.dismiss(None)
