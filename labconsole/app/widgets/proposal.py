"""Proposal pane: intent u_t, action a_t with its arguments, the approval banner, the preview
and (on demand) the policy's raw output."""

from __future__ import annotations

import json
from typing import Any

from rich.text import Text
from textual.containers import VerticalScroll
from textual.widgets import Static

from labconsole.runtime.preview import Prediction


#: (binding id suffix, default key, label) of the keys the approval banner names.
_HINTS = (("approve", "a", "approve"), ("veto", "v", "veto"), ("edit", "e", "edit"), ("like", "l", "approve like this"), ("preview", "p", "preview"))


class ProposalPane(VerticalScroll):
    """What the Operator proposes now, and whether it waits for you."""

    COMPONENT_CLASSES = {"proposal--key", "proposal--action", "proposal--pending", "proposal--experience", "proposal--preview"}
    DEFAULT_CSS = """
    ProposalPane > .proposal--key { color: $text-muted; }
    ProposalPane > .proposal--action { color: $primary; text-style: bold; }
    ProposalPane > .proposal--pending { color: $background; background: $accent; text-style: bold; }
    ProposalPane > .proposal--experience { color: $success; }
    ProposalPane > .proposal--preview { color: $secondary; text-style: italic; }
    """

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.border_title = "Proposal"
        self.border_subtitle = "raw: off"
        self.show_raw = False
        self.proposal: dict[str, Any] | None = None
        self.step = 0
        self.pending: dict[str, Any] | None = None
        self.routed_by = ""
        self.prediction: Prediction | None = None
        self.preview_running = False
        self.edited: dict[str, Any] | None = None  # what a person's edit put in the proposal's place
        self.edited_by = ""

    def compose(self):
        yield Static("waiting for the Operator...", id="proposal-body")
        yield Static("", id="proposal-preview")
        yield Static("", id="proposal-raw")

    def on_resize(self) -> None:
        # A Static's height is measured at the width it had when its text was set: measure
        # again at the new width (the pane narrows and widens with the layout).
        for child in self.query(Static):
            child.refresh(layout=True)

    def set_raw(self, on: bool) -> None:
        self.show_raw = on
        self.border_subtitle = "raw: on" if on else "raw: off"
        self.refresh_body()

    def show(self, proposal: dict[str, Any] | None, step: int) -> None:
        if (proposal, step) != (self.proposal, self.step):
            self.edited, self.edited_by = None, ""
        self.proposal, self.step = proposal, step
        self.refresh_body()

    def set_edited(self, action: dict[str, Any] | None, by: str = "") -> None:
        """The action a person's edit sent instead of the proposal (shown as what was dispatched)."""
        self.edited, self.edited_by = action, by
        self.refresh_body()

    def set_pending(self, action: dict[str, Any] | None, routed_by: str = "") -> None:
        self.pending, self.routed_by = action, routed_by
        if action is None:
            self.prediction, self.preview_running = None, False
        self.refresh_body()

    def set_prediction(self, prediction: Prediction | None, running: bool = False) -> None:
        self.prediction, self.preview_running = prediction, running
        self.refresh_body()
        if prediction is not None or running:
            # Asked for with p: bring it into view, however short the pane.
            preview = self.query_one("#proposal-preview", Static)
            self.call_after_refresh(lambda: self.scroll_to_widget(preview, animate=False, top=True))

    def refresh_body(self) -> None:
        p = self.proposal
        if p is None:
            return
        key = self.get_component_rich_style("proposal--key")
        act = p.get("action") if isinstance(p.get("action"), dict) else {"action": repr(p.get("action"))}
        shown = self.pending if self.pending is not None else act
        edited = self.edited if self.pending is None and isinstance(self.edited, dict) else None
        text = Text()
        if self.pending is not None:
            # What a person must act on comes first: a short pane shows it without scrolling.
            text.append(" AWAITING APPROVAL ", self.get_component_rich_style("proposal--pending"))
            text.append(f"  asked by {self.routed_by}\n" if self.routed_by else "\n", key)
        if edited is not None:
            shown = edited
            text.append("EDITED", self.get_component_rich_style("proposal--pending"))
            text.append(f" by {self.edited_by or 'a person'}: this is what was sent\n", key)
        text.append("action ", key)
        text.append(str(shown.get("action", "?")) + "\n", self.get_component_rich_style("proposal--action"))
        proposed_args = (act.get("args") or {}) if isinstance(act.get("args"), dict) else {}
        for k, v in (shown.get("args") or {}).items():
            text.append(f"  {k} = ", key)
            text.append(argument_text(v))
            if edited is not None and proposed_args.get(k) != v:
                text.append(f"  (proposed {argument_text(proposed_args.get(k))})", key)
            text.append("\n")
        if edited is not None and edited.get("action") != act.get("action"):
            text.append(f"  (proposed {act.get('action')})\n", key)
        text.append(f"step {self.step}  ", key)
        text.append("intent ", key)
        text.append(str(p.get("intent", "")) + "\n", "bold")
        if p.get("used_experience"):
            text.append(f"uses experience {', '.join(p['used_experience'])}\n", self.get_component_rich_style("proposal--experience"))
        if self.pending is not None:
            keymap = getattr(self.app, "keymap", {})
            hints = [(keymap.get(f"approval.{name}", default), label) for name, default, label in _HINTS]
            text.append("  ".join(f"[{k}] {label}" for k, label in hints) + "\n", key)
        self.query_one("#proposal-body", Static).update(text)
        self.query_one("#proposal-preview", Static).update(self._preview_text(key))
        raw = Text()
        if self.show_raw:
            raw.append("\nraw policy output\n", key)
            raw.append(str(p.get("raw", "")))
        self.query_one("#proposal-raw", Static).update(raw)

    def _preview_text(self, key: Any) -> Text:
        text = Text()
        if self.preview_running:
            text.append("preview: running the action on a copy of the lab...\n", self.get_component_rich_style("proposal--preview"))
        elif self.prediction is not None and self.pending is not None:
            head, rows = preview_lines(self.prediction)
            text.append(f"predicted on a copy of the lab: {head}\n", self.get_component_rich_style("proposal--preview"))
            for label, value in rows:
                text.append(f"  {label}: ", key)
                text.append(value + "\n")
        return text


#: Readings a preview compares, with their label, unit and decimals.
_READINGS = (("balance_g", "balance", " g", 2), ("ph", "pH", "", 2), ("ec_us_cm", "EC", " uS/cm", 0))


def preview_lines(prediction: Prediction) -> tuple[str, list[tuple[str, str]]]:
    """The preview as few short lines as it takes (a short pane shows it whole): the outcome,
    then one line per reading that was there before or after, what is held, what the action reported."""
    if prediction.error:
        return f"unavailable ({prediction.error})", []
    p = prediction
    head = ("ok" if p.ok else f"FAULT {p.fault}: {p.message}") + f" after {p.lab_time_s:.1f} s"
    rows: list[tuple[str, str]] = []
    for key, label, unit, places in _READINGS:
        b, a = p.before.get(key), p.after.get(key)
        if b is None and a is None:
            continue
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            change = f" ({a - b:+.{places}f})" if round(a - b, places) else ""
            rows.append((label, f"{b:.{places}f} -> {a:.{places}f}{unit}{change}"))
        else:
            rows.append((label, f"{b} -> {a}{unit}"))
    if p.before.get("holding") != p.after.get("holding"):
        rows.append(("holding", f"{p.before.get('holding')} -> {p.after.get('holding')}"))
    shown = {k for k, *_ in _READINGS} | {"balance_stable", "holding", "gripper", "tool_pose", "joint_pos"}
    for key, value in p.feedback.items():
        if key not in shown:
            rows.append((key, f"{value:.3f}" if isinstance(value, float) else str(value)))
    return head, rows


def argument_text(value: Any) -> str:
    """An argument as a person reads it: JSON, with floats at most 4 decimals
    (``6.925``, not ``6.925000000000001``)."""
    return json.dumps(rounded(value))


def rounded(value: Any) -> Any:
    """``value`` with every float rounded to 4 decimals (lists and dicts copied)."""
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, list):
        return [rounded(v) for v in value]
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    return value
