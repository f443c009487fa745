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
        self._fill()
        self.query_one(DataTable).focus()

    def on_resize(self) -> None:
        super().on_resize()
        self._fill()

    def keys_shown(self, keys: str) -> str:
        """``f1, ?`` for ``f1,question_mark``: the keys as a keyboard names them."""
        out = []
        for key in keys.split(","):
            key = key.strip()
            out.append(key if "+" in key else self.app.get_key_display(Binding(key, "")))
        return ", ".join(out)

    def _fill(self) -> None:
        """Columns that fit the table's width; the description wraps in what is left.

        Wide: where, keys, binding id, what it does. Narrow (under 100 columns): keys, and what
        it does with its scope and binding id under it, so nothing is cut at any width.
        """
        table = self.query_one(DataTable)
        width = table.scrollable_content_region.width or self.app.size.width - 8
        rows = key_rows(self.app.binding_sources(), getattr(self.app, "keymap", {}))
        if (width, len(rows)) == getattr(self, "_filled_for", None):
            return
        self._filled_for = (width, len(rows))
        cursor = table.cursor_row
        table.clear(columns=True)
        keys = [self.keys_shown(r.keys) for r in rows]
        pad = 2  # DataTable's cell padding, each side 1
        if width >= 100:
            widths = [max(len(h), *(len(v) for v in col)) for h, col in (("where", [r.scope for r in rows]), ("keys", keys), ("binding id", [r.id for r in rows]))]
            rest = max(20, width - sum(widths) - pad * 4 - 1)
            for label, w in zip(("where", "keys", "binding id"), widths):
                table.add_column(label, width=w)
            table.add_column("what it does", width=rest)
            for row, key in zip(rows, keys):
                table.add_row(row.scope, key, row.id, Text(row.tooltip or row.description), height=None)
        else:
            key_w = min(16, max(len(k) for k in keys))
            rest = max(16, width - key_w - pad * 2 - 1)
            table.add_column("keys", width=key_w)
            table.add_column("what it does (where, binding id)", width=rest)
            for row, key in zip(rows, keys):
                text = Text(row.tooltip or row.description)
                text.append(f"\n{row.scope} · {row.id}", "dim")
                table.add_row(Text(key), text, height=None)
        if cursor:
            table.move_cursor(row=min(cursor, table.row_count - 1))

    def action_close(self) -> None:
        self.dismiss(None)
