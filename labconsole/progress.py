"""Progress on stderr: the one bar every long run shows, and a headless trial's event lines.

:class:`ProgressBar` is what ``evolve``, ``fleet``, ``reproduce``, the executor and the ALFWorld
streams show (label, bar, done/total, elapsed, remaining, and a line of the command's own
figures); :class:`StderrProgress` prints one line per proposal, block and measurement of one
headless trial. Nothing here touches stdout, which carries the commands' results.
"""

from __future__ import annotations

import sys
from typing import Any, Callable, TextIO


class ProgressBar:
    """A rich progress bar on stderr; ``advance`` moves it on with a line of figures.

    Use it as a context manager (or call :meth:`close`). ``disabled``: nothing is drawn
    (``--quiet``), every call is still safe.
    """

    def __init__(self, total: int, label: str, *, disabled: bool = False) -> None:
        self.total, self.label, self.disabled = total, label, disabled
        self._bar: Any = None
        if not disabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(),
                                 TextColumn("{task.fields[info]}"), console=Console(stderr=True), transient=False)
            self._bar.__enter__()
            self._task = self._bar.add_task(label, total=total, info="")

    def __enter__(self) -> "ProgressBar":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def advance(self, info: str, n: int = 1) -> None:
        """``n`` more done; ``info`` replaces the line of figures beside the bar."""
        if self._bar is not None:
            self._bar.update(self._task, advance=n, info=info)

    def note(self, info: str) -> None:
        """Replace the line of figures without moving the bar."""
        if self._bar is not None:
            self._bar.update(self._task, info=info)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.__exit__(None, None, None)
            self._bar = None


def curve_progress(bar: ProgressBar) -> Callable[[Any], None]:
    """An ``on_trial`` callback for a learning curve's rows: successes so far, the last trial's figures."""
    seen = {"n": 0, "ok": 0}

    def update(row: Any) -> None:
        seen["n"] += 1
        seen["ok"] += int(row.success)
        bar.advance(f"ok {seen['ok']}/{seen['n']}  last: {row.additions} adds, {row.lab_time_s:.0f} s lab, mem {row.memory_size}")

    return update


class StderrProgress:
    """An event-stream subscriber that keeps the user informed without touching stdout."""

    def __init__(self, stream: TextIO | None = None):
        self.out = stream or sys.stderr

    def __call__(self, event: dict[str, Any]) -> None:
        t, data = event["type"], event["data"]
        prefix = f"[{event['t_lab']:8.1f} s] step {event['step']:3d} "
        if t == "trial.start":
            print(f"trial {data['trial_id']}: {data['goal_text']} ({data['method']}, {data['policy']}, seed {data['seed']})", file=self.out)
        elif t == "proposal":
            print(prefix + data["intent"], file=self.out)
        elif t == "gate" and not data["allowed"]:
            print(prefix + f"  BLOCKED {data['code']}: {data['message']}", file=self.out)
        elif t == "dispatch" and not data["ok"]:
            print(prefix + f"  FAULT {data.get('fault')}: {data.get('message')}", file=self.out)
        elif t == "dispatch" and data["action"].get("action") == "measure":
            fb = data["feedback"]
            print(prefix + f"  pH {fb.get('ph')}  EC {fb.get('ec_us_cm')} uS/cm", file=self.out)
        elif t == "trial.end":
            print(f"trial {data['trial_id']}: {'SUCCESS' if data['success'] else 'not reached'}, {data['additions']} additions, {data['gate_intercepts']} gate intercepts, {data['lab_time_s']} s lab time", file=self.out)
        self.out.flush()
