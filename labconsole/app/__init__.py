"""The Textual console. ``run_console`` opens it on one trial of the embedded lab."""

from __future__ import annotations

from typing import Any


def run_console(spec: Any, approval: str = "risky") -> int:
    from labconsole.app.app import LabConsoleApp

    LabConsoleApp(spec, approval=approval).run()
    return 0
