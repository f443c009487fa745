"""``labconsole sql "QUERY" --memory PATH``: one read-only query on an experience bank.

Exactly one query statement, on a read-only connection with external access disabled
(memory/readonly.py): no writes, no files read or written, no extensions. DuckDB allows one
writer per file and, while a console or a benchmark has the bank open for writing, no other
process may open it at all; then this command copies the file (and its write-ahead log) to a
temporary folder, says so on stderr, and queries the copy, read-only as well. Tables and views
are described in docs/memory.md.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import os
import shutil
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Sequence

MEMORY_ENV = "LABCONSOLE_MEMORY"
#: Longest cell the table format prints before eliding (--json and --csv print everything).
TABLE_CELL_CHARS = 60
TABLES_HINT = (
    "tables: trials, steps, experiences, experience_events, retrievals, bank_meta; views: "
    "experience_usefulness, memory_growth, gate_intercepts, retrieval_hit_rates, experience_provenance, model_costs "
    "(docs/memory.md)"
)


def register(subparsers: Any) -> None:
    """Add the ``sql`` command (CLI plug-in, docs/contracts.md)."""
    parser = subparsers.add_parser(
        "sql", help="run a SQL query on an experience bank (read-only)",
        description="Run one SQL query on an experience bank, read-only. " + TABLES_HINT + ".")
    parser.add_argument("query", metavar="QUERY", help='SQL text, e.g. "SELECT * FROM memory_growth"')
    add_memory_argument(parser)
    fmt = parser.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="print rows as a JSON list of objects")
    fmt.add_argument("--csv", action="store_true", help="print rows as CSV with a header line")
    parser.set_defaults(func=handle)


def add_memory_argument(parser: argparse.ArgumentParser) -> None:
    """The shared ``--memory PATH`` option (default: $LABCONSOLE_MEMORY)."""
    parser.add_argument("--memory", metavar="PATH", default=os.environ.get(MEMORY_ENV),
                        help=f"experience bank file (DuckDB); default ${MEMORY_ENV}")


def memory_path(args: argparse.Namespace) -> str:
    """The bank path from --memory, or a BankError saying how to give one."""
    from memory import BankError

    if not args.memory:
        raise BankError(f"no experience bank given: pass --memory PATH or set ${MEMORY_ENV}")
    return str(args.memory)


@contextmanager
def open_for_reading(path: str) -> Iterator[Any]:
    """The bank for ``labconsole memory``'s reads (its API, not SQL); a private copy if locked."""
    from memory import BankError, ExperienceBank

    try:
        bank = ExperienceBank(path, read_only=True)
    except BankError as exc:
        if "locked" not in str(exc):
            raise
        with tempfile.TemporaryDirectory(prefix="labconsole-sql-") as tmp:
            copy = Path(tmp) / Path(path).name
            shutil.copy2(path, copy)
            if Path(path + ".wal").exists():
                shutil.copy2(path + ".wal", str(copy) + ".wal")
            _say_copy(path)
            # Read-write on our private copy, so DuckDB replays the copied write-ahead log.
            try:
                bank = ExperienceBank(copy)
            except Exception as copy_exc:  # a torn copy: say what to do rather than trace back
                raise BankError(f"the copy of {path} taken while it was being written is unreadable "
                                f"({copy_exc}); retry, or query through the running process") from copy_exc
            try:
                yield bank
            finally:
                bank.close()
        return
    try:
        yield bank
    finally:
        bank.close()


def _say_copy(path: str) -> None:
    """Tell the user that a locked bank is read through a private copy, and what that means."""
    print(
        f"note: {path} is open for writing by another process (DuckDB allows one writer and "
        f"then no readers), so this query runs on a copy taken just now; changes the writer "
        f"commits later are not in it. If the copy will not open, retry, or have the running "
        f"process write a snapshot (ExperienceBank.snapshot).",
        file=sys.stderr,
    )


def run_query(path: str, query: str) -> tuple[list[str], list[tuple]]:
    """One read-only query on the bank file (memory/readonly.py); a private copy if locked."""
    from memory import BankError
    from memory.readonly import check_query, private_copy, query_file

    check_query(query)  # refused before any file is touched or copied
    try:
        return query_file(path, query)
    except BankError as exc:
        if "locked" not in str(exc):
            raise
    with private_copy(path) as copy:
        _say_copy(path)
        try:
            return query_file(copy, query)
        except BankError as copy_exc:
            if "query failed" in str(copy_exc):
                raise
            raise BankError(f"the copy of {path} taken while it was being written is unreadable "
                            f"({copy_exc}); retry, or query through the running process") from copy_exc


def handle(args: argparse.Namespace) -> int:
    from memory import BankError

    try:
        path = memory_path(args)
        try:
            columns, rows = run_query(path, args.query)
        except BankError as exc:
            if str(exc).startswith("no experience bank"):
                raise
            raise BankError(f"{exc}\n{TABLES_HINT}") from exc
    except BankError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    write_rows(columns, rows, "json" if args.json else "csv" if args.csv else "table", sys.stdout)
    return 0


def _jsonable(value: Any) -> Any:
    if isinstance(value, (_dt.datetime, _dt.date, _dt.time)):
        return value.isoformat()
    if isinstance(value, str) and value[:1] in "[{":
        return value  # JSON columns arrive as text; keep them verbatim
    return value


def write_rows(columns: Sequence[str], rows: Sequence[Sequence[Any]], fmt: str, out: Any) -> None:
    """Print query results as ``table`` (people), ``json`` (list of objects) or ``csv``."""
    if fmt == "json":
        json.dump([{c: _jsonable(v) for c, v in zip(columns, row)} for row in rows], out, default=str, indent=1)
        out.write("\n")
        return
    if fmt == "csv":
        # Data for a file or a pipe goes out as it is; on a terminal its control characters are escaped.
        tty = hasattr(out, "isatty") and out.isatty()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow([shown(c) for c in columns] if tty else columns)
        writer.writerows([["" if v is None else shown(v) if tty and isinstance(v, str) else v for v in row] for row in rows])
        return
    columns = [shown(c) for c in columns]
    cells = [[_cell(v) for v in row] for row in rows]
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(columns)]
    line = lambda values: "  ".join(v.ljust(w) for v, w in zip(values, widths)).rstrip()  # noqa: E731
    if columns:
        out.write(line(columns) + "\n")
        out.write(line(["-" * w for w in widths]) + "\n")
    for row in cells:
        out.write(line(row) + "\n")
    out.write(f"({len(rows)} row{'s' if len(rows) != 1 else ''})\n")


def shown(value: Any, limit: int = 100_000) -> str:
    """``value`` as text for a terminal: what a bank holds may hold control characters (an escape
    sequence retitles the terminal, clears it or fakes output); they are written as ``\\xNN``."""
    from recordings.text import printable

    return printable(value, limit=limit)


def _cell(value: Any) -> str:
    if value is None:
        return "NULL"
    if isinstance(value, float):
        text = f"{value:.6g}"
    else:
        text = str(value)
    text = shown(text.replace("\n", " "), limit=TABLE_CELL_CHARS + 1)
    return text if len(text) <= TABLE_CELL_CHARS else text[: TABLE_CELL_CHARS - 1] + "…"
