"""Help screen: every key, its binding id (for the keymap file) and what it does."""

from __future__ import annotations

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.widgets import DataTable, Label, Markdown

from labconsole.app.keys import key_rows
from labconsole.app.screens.dialog import Dialog

INTRO = """\
**LabEvolver lab console.** The trial runs in the background; when the approval mode sends an
action to you, the Proposal pane says *AWAITING APPROVAL*. Approve, veto (with a reason, which
becomes safety experience) or edit it (the gate checks the edit again). `ctrl+p` opens the command
palette. Remap any key by its id in `~/.config/labconsole/keymap.toml` (`"approval.approve" = "y"`).
"""


class HelpScreen(Dialog[None]):
    """Keys by scope; Esc or F1 closes."""

    BINDINGS = [Binding("escape,f1,q", "close", "Close help", id="help.close", tooltip="Back to where you were")]

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog", id="help"):
            yield Label("Help", classes="dialog-title")
            yield Markdown(INTRO, id="help-intro")
            yield DataTable(id="help-keys", cursor_type="row", zebra_stripes=True)

    def on_mount(self) -> None:
        super().on_mount()
        table = self.query_one(DataTable)
        rows = key_rows(self.app.binding_sources(), getattr(self.app, "keymap", {}))
        # Fixed widths, and the description wraps in what is left: nothing runs off the dialog,
        # whatever the terminal's width (the dialog is 95 % of it, at most 180 columns).
        widths = [max(len(h), *(len(getattr(r, a)) for r in rows)) for h, a in (("where", "scope"), ("keys", "keys"), ("binding id", "id"))]
        dialog = self.app.size.width if self.app.size.width < 140 else min(180, int(self.app.size.width * 0.95))
        rest = max(24, dialog - sum(widths) - 2 * 4 - 10)  # cell padding, dialog border and padding, scrollbar
        for (label, width) in zip(("where", "keys", "binding id"), widths):
            table.add_column(label, width=width)
        table.add_column("what it does", width=rest)
        for row in rows:
            table.add_row(row.scope, row.keys, row.id, Text(row.tooltip or row.description), height=None)
        table.focus()

    def action_close(self) -> None:
        self.dismiss(None)
