"""What to tell a person about a bank that will not open: who holds it, what a damaged one needs.

Shared by the commands (``commands/_errors.py``) and the console's event log, so both give the
same advice.
"""

from __future__ import annotations

import re

_LOCK_PID = re.compile(r"Conflicting lock is held in (?P<prog>\S.*?) \(PID (?P<pid>\d+)\)")
_BANK_PATH = re.compile(r'file "(?P<path>[^"]+)"')


def explain_bank_error(message: str, path: str | None = None) -> str:
    """A bank error as advice: who holds a locked bank and what to do, what a damaged one needs.

    ``message`` is the BankError's (or DuckDB's) text; ``path`` the bank file when known.
    """
    lock = _LOCK_PID.search(message)
    if path is None:
        m = _BANK_PATH.search(message)
        path = m.group("path") if m else "the bank"
    if lock or "lock" in message.lower() and "conflicting" in message.lower():
        who = f"process {lock.group('pid')} ({lock.group('prog')})" if lock else "another process"
        return (f"{path} is in use by {who}: DuckDB lets one process at a time open a bank for writing. "
                f"Wait for that process to finish (or stop it), give this run a bank of its own (--memory OTHER.duckdb), "
                f"or read it with `labconsole sql` / `labconsole memory stats`, which query a copy. "
                f"To copy it by hand, copy {path} together with {path}.wal (the .wal holds commits not yet in the .duckdb).")
    if "not a valid DuckDB database" in message:
        return (f"{path} is not an experience bank (not a DuckDB database file). "
                "Give --memory the path of a bank (.duckdb), or a new path to create one there.")
    if "checksum" in message.lower() or "Corrupt database" in message or "Could not read enough bytes" in message:
        return (f"{path} is damaged ({message.strip()}). Nothing was written to it. "
                "Restore it from a copy (the .duckdb and its .wal together), or give --memory a new path to start a fresh bank.")
    return message
