"""The Textual console. ``run_console`` opens it on one trial of the embedded lab; ``run_replay``
on a recording."""

from __future__ import annotations

from typing import Any


def run_console(spec: Any, approval: str = "risky", speed: float | None = None) -> int:
    """Open the console on ``spec`` (a RunSpec); returns the process exit code."""
    from labconsole.app.app import LabConsoleApp
    from labconsole.app.settings import SettingsError

    try:
        app = LabConsoleApp(spec, approval=approval, speed=speed)
    except SettingsError as exc:
        import sys

        print(f"labconsole: {exc}", file=sys.stderr)
        return 2
    app.run()
    return 0


def run_replay(path: str, memory: str | None = None) -> int:
    """Open the console's replay screen on the MCAP recording ``path``."""
    from labconsole.app.app import LabConsoleApp

    LabConsoleApp(replay=path, memory=memory).run()
    return 0
