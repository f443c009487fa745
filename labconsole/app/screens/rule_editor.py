"""Approval-rule editor: create ("approve actions like this"), change or delete a rule."""

from __future__ import annotations

from dataclasses import dataclass

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Vertical, VerticalScroll
from textual.widgets import Button, Input, Label, Select

from labconsole.app.screens.dialog import Dialog, dialog_foot

from agents.safety.approval import ApprovalRule


@dataclass(frozen=True)
class RuleEdit:
    """The editor's answer: the rule to keep (None with ``delete``) and the one it replaces."""

    rule: ApprovalRule | None
    original_id: str | None
    delete: bool = False


def rule_from_fields(rule_id: str, effect: str, action: str, arg: str, max_value: str, note: str, over: str) -> ApprovalRule:
    """Build a rule from the editor's text fields; ValueError names the bad field."""
    rule_id = rule_id.strip()
    if not rule_id:
        raise ValueError("id: give the rule a name")
    if effect not in ("allow", "ask", "deny"):
        raise ValueError("effect: allow, ask or deny")
    value: float | None = None
    if max_value.strip():
        try:
            value = float(max_value)
        except ValueError:
            raise ValueError(f"at most: {max_value!r} is not a number") from None
    if value is not None and not arg.strip():
        raise ValueError("at most: name the argument it limits (e.g. mass_g)")
    return ApprovalRule(id=rule_id, effect=effect, action=action.strip() or "*", arg=arg.strip() or None, max_value=value, note=note.strip(),
                        over=tuple(x.strip() for x in over.split(",") if x.strip()))


class RuleEditor(Dialog[RuleEdit | None]):
    """Edit one approval rule; ctrl+s saves, Esc cancels."""

    BINDINGS = [
        Binding("ctrl+s", "save", "Save rule", id="rule.save", tooltip="Save the rule; it applies from the next action"),
        Binding("escape", "cancel", "Cancel", id="rule.cancel", tooltip="Close without changing the rules"),
    ]

    def __init__(self, rule: ApprovalRule, *, new: bool, title: str = "") -> None:
        super().__init__()
        self.rule, self.new = rule, new
        self.title_text = title or ("New approval rule" if new else f"Approval rule {rule.id}")

    def compose(self) -> ComposeResult:
        r = self.rule
        with Vertical(classes="dialog", id="rule-editor"):
            yield Label(f"{self.title_text}: ctrl+s saves, Esc cancels. Rules: deny > ask > allow; 'over' lets an allow beat those ask rules.", classes="dialog-title")
            with VerticalScroll(classes="dialog-body"):
                with Grid(id="rule-grid", classes="form"):
                    yield Label("id")
                    yield Input(r.id, id="rule-id", compact=True)
                    yield Label("effect")
                    yield Select([(e, e) for e in ("allow", "ask", "deny")], value=r.effect, allow_blank=False, id="rule-effect", compact=True)
                    yield Label("action")
                    yield Input(r.action, id="rule-action", placeholder="pour, dispense, ... or * for any", compact=True)
                    yield Label("argument")
                    yield Input(r.arg or "", id="rule-arg", placeholder="e.g. mass_g (optional)", compact=True)
                    yield Label("at most")
                    yield Input("" if r.max_value is None else f"{r.max_value:g}", id="rule-max", placeholder="e.g. 0.5 (optional)", compact=True)
                    yield Label("over")
                    yield Input(", ".join(r.over), id="rule-over", placeholder="ask rule ids this allow rule beats", compact=True)
                    yield Label("note")
                    yield Input(r.note, id="rule-note", compact=True)
            buttons = [Button("Save", variant="primary", id="rule-save")]
            if not self.new:
                buttons.append(Button("Delete", variant="error", id="rule-delete"))
            buttons.append(Button("Cancel", id="rule-cancel"))
            yield from dialog_foot("rule-error", buttons)

    def _value(self, wid: str) -> str:
        return self.query_one(f"#{wid}", Input).value

    def action_save(self) -> None:
        try:
            rule = rule_from_fields(self._value("rule-id"), str(self.query_one("#rule-effect", Select).value), self._value("rule-action"), self._value("rule-arg"), self._value("rule-max"), self._value("rule-note"), self._value("rule-over"))
        except ValueError as exc:
            field = {"id": "rule-id", "effect": "rule-effect", "at most": "rule-max"}.get(str(exc).split(":", 1)[0])
            self.show_error("rule-error", f"Not saved: {exc}", self.query_one(f"#{field}") if field else None)
            return
        self.dismiss(RuleEdit(rule, None if self.new else self.rule.id))

    def action_cancel(self) -> None:
        self.dismiss(None)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "rule-save":
            self.action_save()
        elif event.button.id == "rule-delete":
            self.dismiss(RuleEdit(None, self.rule.id, delete=True))
        else:
            self.dismiss(None)
