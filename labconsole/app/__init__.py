"""The Textual console. ``run_console`` opens it on one trial of the embedded lab; ``run_replay``
on a recording."""

from __future__ import annotations

from typing import Any


def run_console(spec: Any, approval: str = "risky", speed: float | None = None, scratch: Any = None) -> int:
    """Open the console on ``spec`` (a RunSpec); returns the process exit code.

    ``scratch`` (a :class:`labconsole.scratch_bank.ScratchBank`): the trials learn in its copy;
    what the person chose at quit (merge, drop, keep) is done once the console has let go of it.
    """
    import sys

    from labconsole.app.app import LabConsoleApp
    from labconsole.app.settings import SettingsError

    try:
        app = LabConsoleApp(spec, approval=approval, speed=speed, scratch=scratch)
    except SettingsError as exc:
        print(f"labconsole: {exc}", file=sys.stderr)
        return 2
    app.run()
    if scratch is not None:
        print(f"labconsole: {settle_scratch(scratch, app.scratch_decision)}", file=sys.stderr)
    return 0


def settle_scratch(scratch: Any, decision: str | None) -> str:
    """Merge, drop or keep the scratch bank as decided (kept when undecided); what was done."""
    from labconsole.scratch_bank import ScratchError

    if decision == "merge":
        try:
            return f"merged the scratch bank into {scratch.merge()}"
        except ScratchError as exc:
            return str(exc)
    if decision == "drop":
        scratch.drop()
        return f"dropped the scratch bank; {scratch.original} is as it was"
    return f"kept the scratch bank at {scratch.path}; {scratch.original} is as it was (labconsole run --memory {scratch.path} goes on with it)"


def run_replay(path: str, memory: str | None = None) -> int:
    """Open the console's replay screen on the MCAP recording ``path``."""
    from labconsole.app.app import LabConsoleApp

    LabConsoleApp(replay=path, memory=memory).run()
    return 0
