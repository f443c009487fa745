"""Memory screen: SQL over the experience bank, saved example queries, a record's detail and history."""

from __future__ import annotations

import json
import re
import time
from dataclasses import asdict, is_dataclass
from typing import Any

from rich.text import Text
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, VerticalScroll
from textual.message import Message
from textual.screen import Screen
from textual.widgets import DataTable, Header, OptionList, Static, TextArea

from labconsole.app.example_queries import EXAMPLE_QUERIES
from labconsole.app.sql_errors import sql_error_text
from labconsole.app.widgets.key_footer import KeyFooter
from memory import BankError
from memory.readonly import check_query

#: Longest cell the results table shows (the detail pane shows a record in full).
CELL_CHARS = 80
#: Rows the results table shows at most (the query is asked for no more, and for the total).
MAX_ROWS = 1000
#: The column the paged query adds for the total row count.
_TOTAL = "__labconsole_total_rows__"
_EXP_ID = re.compile(r"^exp-[0-9a-f]{6,}$")

DEFAULT_QUERY = "SELECT kind, id, text, score, uses, successes FROM experience_usefulness ORDER BY score DESC LIMIT 50;"


def paged(query: str) -> str | None:
    """``query`` asked for its first MAX_ROWS rows and the total, in one statement; None for a
    statement that is not a plain query (DESCRIBE, SHOW, SUMMARIZE, EXPLAIN, PRAGMA run as typed).

    A result of two million rows is counted by DuckDB, not fetched, copied and dropped.
    """
    body = query.strip().rstrip(";").strip()
    words = body.split(None, 1)
    if not words or words[0].upper() not in ("SELECT", "WITH", "FROM", "VALUES", "TABLE"):
        return None
    return f'SELECT *, count(*) OVER () AS "{_TOTAL}" FROM (\n{body}\n) LIMIT {MAX_ROWS}'


def first_page(bank: Any, query: str) -> tuple[list[str], list[tuple], int]:
    """(columns, at most MAX_ROWS rows, total rows) of ``query`` on ``bank``."""
    wrapped = paged(query)
    if wrapped is not None:
        try:
            columns, rows = bank.sql(wrapped)
        except BankError:
            columns = None  # it would not wrap (a comment first, say): run it as typed
        if columns is not None and columns and columns[-1] == _TOTAL:
            total = int(rows[0][-1]) if rows else 0
            return columns[:-1], [tuple(r[:-1]) for r in rows], total
    columns, rows = bank.sql(query)
    return columns, rows[:MAX_ROWS], len(rows)


class QueryFinished(Message, bubble=False):
    """A query ran (rows, and ``total`` rows in all) or failed (error)."""

    def __init__(self, query: str, columns: list[str], rows: list[tuple], error: str | None, elapsed_s: float, total: int = 0) -> None:
        super().__init__()
        self.query, self.columns, self.rows, self.error, self.elapsed_s, self.total = query, columns, rows, error, elapsed_s, total


class RecordLoaded(Message, bubble=False):
    """An experience record and its history, for the detail pane."""

    def __init__(self, exp_id: str, record: dict[str, Any] | None, history: list[dict[str, Any]], error: str | None) -> None:
        super().__init__()
        self.exp_id, self.record, self.history, self.error = exp_id, record, history, error


class MemoryScreen(Screen):
    """Query the bank the console's trials use (or a bank file opened read-only)."""

    BINDINGS = [
        Binding("ctrl+r,f5", "run_query", "Run query", id="memory.run", tooltip="Run the SQL in the editor (read-only)"),
        Binding("ctrl+o", "focus_examples", "Examples", id="memory.examples", tooltip="Pick a saved example query"),
        Binding("f7", "select_all", "Select all", id="memory.select_all", tooltip="Select the whole query, to type a new one over it"),
        Binding("ctrl+l", "clear", "Clear", id="memory.clear", tooltip="Clear the editor for a new query"),
        Binding("escape,f2", "close", "Back", id="memory.close", tooltip="Back to the run screen"),
    ]

    def __init__(self, bank_source: Any) -> None:
        """``bank_source()`` returns an ExperienceBank or raises BankError saying why there is none."""
        super().__init__()
        self.bank_source = bank_source
        self.last: QueryFinished | None = None

    def compose(self) -> ComposeResult:
        yield Header(icon="⚗")
        with Horizontal(id="memory-top"):
            editor = TextArea(DEFAULT_QUERY, language="sql", id="sql-editor", soft_wrap=True, show_line_numbers=True)
            editor.border_title = "SQL (ctrl+r runs)"
            yield editor
            examples = OptionList(*[title for title, _ in EXAMPLE_QUERIES], id="examples")
            examples.border_title = "Example queries"
            yield examples
        with Horizontal(id="memory-bottom"):
            results = DataTable(id="results", cursor_type="row", zebra_stripes=True)
            results.border_title = "Results"
            yield results
            with VerticalScroll(id="record") as record:
                record.border_title = "Record"
                yield Static("select a row with an experience id to see the record and its history", id="record-body")
        yield Static(id="memory-status")
        yield KeyFooter()

    def on_mount(self) -> None:
        self.sub_title = "Memory: the experience bank"
        self.query_one(TextArea).cursor_blink = getattr(self.app, "cursor_blink", True)
        self.query_one(TextArea).focus()
        self.action_run_query()

    # ------------------------------------------------------------------ queries

    def action_run_query(self) -> None:
        query = self.query_one("#sql-editor", TextArea).text.strip()
        if not query:
            return
        try:
            # One query statement; the bank runs it on a separate read-only connection with
            # external access off (memory/readonly.py), so this check is for a clear message.
            check_query(query)
        except BankError as exc:
            self._show_status(Text(sql_error_text(str(exc)), style="bold red"))
            return
        self._show_status(Text("running..."))
        self._run(query)

    @work(thread=True, exclusive=True, exit_on_error=False, group="sql", description="run a SQL query on the bank")
    def _run(self, query: str) -> None:
        t0 = time.perf_counter()
        try:
            columns, rows, total = first_page(self.bank_source(), query)
            self.post_message(QueryFinished(query, columns, rows, None, time.perf_counter() - t0, total))
        except Exception as exc:  # BankError, or no bank: shown in the status line
            self.post_message(QueryFinished(query, [], [], str(exc), time.perf_counter() - t0))

    def on_query_finished(self, message: QueryFinished) -> None:
        self.last = message
        table = self.query_one("#results", DataTable)
        table.clear(columns=True)
        if message.error:
            # Nothing of the last query stays on screen to be read as this one's result.
            table.border_title = "Results: none, the query failed (see below)"
            self.query_one("#record-body", Static).update("")
            self._show_status(Text(sql_error_text(message.error), style="bold red"))
            return
        table.add_columns(*message.columns)
        for i, row in enumerate(message.rows):
            table.add_row(*[_cell(v) for v in row], key=str(i))
        total = max(message.total, len(message.rows))
        table.border_title = f"Results: {total:,} row{'' if total == 1 else 's'}"
        timing = f" in {message.elapsed_s * 1000:.0f} ms" if getattr(self.app, "show_timings", True) else ""
        more = f", first {len(message.rows):,} shown (add ORDER BY / WHERE to choose them)" if total > len(message.rows) else ""
        self._show_status(Text(f"{total:,} row{'' if total == 1 else 's'}{more}{timing}"))

    def _show_status(self, text: Text) -> None:
        self.query_one("#memory-status", Static).update(text)

    # ------------------------------------------------------------------ examples

    def action_select_all(self) -> None:
        editor = self.query_one("#sql-editor", TextArea)
        editor.focus()
        editor.select_all()

    def action_clear(self) -> None:
        editor = self.query_one("#sql-editor", TextArea)
        editor.text = ""
        editor.focus()

    def action_focus_examples(self) -> None:
        self.query_one("#examples", OptionList).focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        _, sql = EXAMPLE_QUERIES[event.option_index]
        editor = self.query_one("#sql-editor", TextArea)
        editor.text = sql
        editor.focus()
        self.action_run_query()

    def load_example(self, index: int) -> None:
        """Put example ``index`` in the editor and run it (the command palette uses this)."""
        self.query_one("#sql-editor", TextArea).text = EXAMPLE_QUERIES[index][1]
        self.action_run_query()

    # ------------------------------------------------------------------ record detail

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        if self.last is None or event.row_key is None or event.row_key.value is None:
            return
        row = self.last.rows[int(event.row_key.value)]
        exp_id = _experience_id(self.last.columns, row)
        if exp_id is not None:
            self._load_record(exp_id)

    @work(thread=True, exclusive=True, exit_on_error=False, group="record", description="load an experience record")
    def _load_record(self, exp_id: str) -> None:
        try:
            bank = self.bank_source()
            history = bank.history(exp_id)
            try:
                found = bank.get(exp_id)
                record = asdict(found) if is_dataclass(found) else dict(found)
            except Exception:
                record = None  # forgotten: the history still says why
            self.post_message(RecordLoaded(exp_id, dict(record) if record else None, history, None))
        except Exception as exc:
            self.post_message(RecordLoaded(exp_id, None, [], str(exc)))

    def on_record_loaded(self, message: RecordLoaded) -> None:
        text = Text()
        text.append(f"{message.exp_id}\n", "bold")
        if message.error:
            text.append(message.error, "red")
        elif message.record is None:
            text.append("not live (forgotten or rolled back); history below\n", "yellow")
        else:
            r = message.record
            for key in ("kind", "task", "score", "reinforcements", "merges", "uses", "successes", "failures", "trial_id", "step_first", "step_last"):
                if key in r:
                    text.append(f"{key}: ", "dim")
                    text.append(f"{r[key]}\n")
            text.append("text: ", "dim")
            text.append(f"{r.get('text')}\n")
            text.append("condition: ", "dim")
            text.append(json.dumps(r.get("condition"), default=str) + "\n")
            text.append("payload: ", "dim")
            text.append(json.dumps(r.get("payload"), default=str) + "\n")
        if message.history:
            text.append("\nhistory\n", "bold")
            for h in message.history:
                delta = h.get("delta")
                text.append(f"{h.get('event_id'):>5} {h.get('op'):<9}", "bold")
                text.append(f" {delta:+.2f}" if isinstance(delta, (int, float)) else "      ")
                score = h.get("score_after")
                text.append(f" -> {score:.2f}" if isinstance(score, (int, float)) else "")
                text.append(f"  tick {h.get('tick')}  {h.get('trial_id') or ''}  {h.get('reason') or ''}\n", "dim")
        self.query_one("#record-body", Static).update(text)

    def action_close(self) -> None:
        self.app.pop_screen()


def _cell(value: Any) -> str:
    text = json.dumps(value, default=str) if isinstance(value, (dict, list)) else str(value)
    return text if len(text) <= CELL_CHARS else text[: CELL_CHARS - 1] + "…"


def _experience_id(columns: list[str], row: tuple) -> str | None:
    """The experience id a result row is about (an ``id`` or ``experience_id`` column)."""
    for name in ("id", "experience_id"):
        if name in columns:
            value = row[columns.index(name)]
            if isinstance(value, str) and _EXP_ID.match(value):
                return value
    for value in row:
        if isinstance(value, str) and _EXP_ID.match(value):
            return value
    return None
