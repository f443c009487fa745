"""``labconsole bench console_latency``: key press to screen latency while a trial runs at 100x.

The key is ``r`` (show / hide the policy's raw output). Its effect is visible in the Proposal
pane's border: ``raw: on`` / ``raw: off``. A press counts from the moment its bytes are handed
to the console until that text is on the screen.

Two ways to measure (``--terminal``):

- ``inprocess``: the real app, rendering to a driver that timestamps every write (no
  terminal emulator). The key event enters where a terminal driver's input thread would put
  it; latency = first frame written that shows the change. Precise; excludes the terminal.
- ``tmux``: the real ``labconsole run`` program in a tmux pane; ``tmux send-keys``, then
  ``tmux capture-pane`` polled (every 3 ms) until the text shows. Includes the pty and tmux;
  the polling adds up to one capture plus 3 ms (the capture's median cost is reported) to each
  figure, so it is an upper bound.

Both run a real pH trial on the embedded lab at ``--speed`` (default 100x real time) with
approval mode ``never``, so the lab is busy the whole time (a trial that ends is started again,
between presses); ``while_running`` has the presses made while a trial ran.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

NAME = "console_latency"
HELP = "key press to screen latency of the console while a trial runs at 100x real time (target <= 100 ms)"
TARGET_MS = 100.0
POLL_S = 0.003  # tmux mode: pause between screen captures


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--terminal", choices=["inprocess", "tmux", "both"], default="both", help="where to measure (default both; tmux is skipped when not installed)")
    parser.add_argument("--presses", type=int, default=40, help="key presses per measurement (default 40)")
    parser.add_argument("--interval", type=float, default=0.15, help="wall seconds between presses (default 0.15)")
    parser.add_argument("--speed", type=float, default=100.0, help="lab seconds per wall second of the trial (default 100)")
    parser.add_argument("--seed", type=int, default=1, help="trial seed (default 1)")
    parser.add_argument("--size", default="200x50", help="terminal size COLSxROWS (default 200x50)")
    parser.add_argument("--lab", choices=["process", "thread"], default="process", help="where the console runs the lab: its own process (default) or a thread of the UI process")


def _summary(latencies_s: list[float]) -> dict[str, Any]:
    if not latencies_s:
        return {"n": 0}
    ms = sorted(x * 1000 for x in latencies_s)
    q = lambda p: ms[min(len(ms) - 1, int(round(p * (len(ms) - 1))))]  # noqa: E731
    return {"n": len(ms), "p50_ms": round(q(0.5), 2), "p95_ms": round(q(0.95), 2), "max_ms": round(ms[-1], 2), "mean_ms": round(statistics.fmean(ms), 2),
            "within_target": sum(1 for x in ms if x <= TARGET_MS)}


# ---------------------------------------------------------------------------------------- in process

def _timed_driver() -> Any:
    """A driver that renders like a terminal driver (the app composes and writes frames) but
    keeps each frame with the time it was written (a class made here: Textual loads lazily)."""
    from textual.drivers.headless_driver import HeadlessDriver

    class TimedDriver(HeadlessDriver):
        frames: list[tuple[float, str]] = []
        changed = threading.Condition()

        @property
        def is_headless(self) -> bool:
            return False

        def write(self, data: str) -> None:
            with TimedDriver.changed:
                TimedDriver.frames.append((time.perf_counter(), data))
                TimedDriver.changed.notify_all()

    return TimedDriver


def _drawn_at(frames_of: Any, start: int, want: str, deadline: float) -> float | None:
    """When a frame written after frame ``start`` first shows ``want`` (None: not by ``deadline``)."""
    with frames_of.changed:
        while time.perf_counter() < deadline:
            for t, data in frames_of.frames[start:]:
                if want in data:
                    return t
            start = len(frames_of.frames)
            frames_of.changed.wait(0.05)
    return None


def _press_keys(app: Any, driver: Any, frames_of: Any, spec: Any, args: argparse.Namespace, rec: dict[str, list[Any]]) -> None:
    """Press ``r`` (raw output on/off) ``args.presses`` times; each latency is key to the frame that shows it."""
    from textual import events

    screen = app.run_screen
    assert screen is not None
    for i in range(args.presses):
        time.sleep(args.interval)
        if screen.live is not None and screen.live.finished:
            # Keep the lab busy: the same trial again (as the New-trial dialog would).
            app.call_from_thread(screen.start_trial, spec, args.speed)
            time.sleep(0.5)
        want = "raw: on" if i % 2 == 0 else "raw: off"
        with frames_of.changed:
            start = len(frames_of.frames)
        live = screen.live
        rec["running"].append(live is not None and not live.finished)
        t0 = time.perf_counter()
        driver.process_message(events.Key("r", "r"))
        seen = _drawn_at(frames_of, start, want, t0 + 5.0)
        if seen is None:
            rec["errors"].append(f"press {i}: {want!r} never drawn")
        else:
            rec["latencies"].append(seen - t0)
            rec["during"].append(rec["running"][-1])


def _measure_inprocess(args: argparse.Namespace, size: tuple[int, int]) -> dict[str, Any]:
    from agents.goals import Goal
    from labconsole.app.app import LabConsoleApp
    from labconsole.app.settings import ConsoleSettings
    from labconsole.session import RunSpec

    frames_of = _timed_driver()
    spec = RunSpec(goal=Goal(task="ph", target_ph=5.0), seed=args.seed, max_steps=400, camera_events=True)
    app = LabConsoleApp(spec, approval="never", speed=args.speed, settings=ConsoleSettings(lab_process=getattr(args, "lab", "process") == "process"))
    app.driver_class = frames_of
    rec: dict[str, list[Any]] = {"latencies": [], "running": [], "during": [], "errors": []}
    out: dict[str, Any] = {}

    async def main() -> None:
        async with app.run_test(headless=False, size=size) as pilot:
            # The trial must be under way: wait for its first dispatches.
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                screen = app.run_screen
                if screen is not None and screen.model.step >= 3:
                    break
                await pilot.pause(0.05)
            thread = threading.Thread(target=_press_keys, args=(app, app._driver, frames_of, spec, args, rec), daemon=True)
            thread.start()
            while thread.is_alive():
                await asyncio.sleep(0.05)
            screen = app.run_screen
            out["lab_time_s_at_end"] = screen.model.t_lab if screen else None
            if screen is not None:
                screen.shutdown()
            app.exit()

    asyncio.run(main())
    latencies = rec["latencies"]
    return {**_summary(latencies), "while_running": _summary([x for x, r in zip(latencies, rec["during"]) if r]), "presses": args.presses,
            "presses_while_running": sum(rec["running"]), "errors": rec["errors"], **out}


# ---------------------------------------------------------------------------------------- tmux

def _tmux(*args: str, **kw: Any) -> subprocess.CompletedProcess:
    return subprocess.run(["tmux", *args], capture_output=True, text=True, **kw)


def _measure_tmux(args: argparse.Namespace, size: tuple[int, int]) -> dict[str, Any]:
    exe = Path(sys.executable).with_name("labconsole")
    name = f"labconsole-bench-{uuid.uuid4().hex[:8]}"
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    config = tempfile.NamedTemporaryFile("w", suffix=".toml", prefix="labconsole-bench-", delete=False)
    config.write(f"lab_process = {'true' if getattr(args, 'lab', 'process') == 'process' else 'false'}\n")
    config.close()
    cmd = f"env -u COLUMNS -u LINES LABCONSOLE_SPEED={args.speed:g} LABCONSOLE_CONFIG={config.name} {exe} run --seed {args.seed} --approval never --max-steps 400"
    subprocess.run(["tmux", "new-session", "-d", "-s", name, "-x", str(size[0]), "-y", str(size[1]), cmd], check=True, env=env)
    latencies: list[float] = []
    captures: list[float] = []
    running: list[bool] = []
    during: list[bool] = []
    errors: list[str] = []
    try:
        def screen() -> str:
            t = time.perf_counter()
            out = _tmux("capture-pane", "-p", "-t", name).stdout
            captures.append(time.perf_counter() - t)
            return out

        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not re.search(r"step +([3-9]|\d\d+) ", screen()):
            time.sleep(0.1)
        for i in range(args.presses):
            time.sleep(args.interval)
            if re.search(r" (FINISHED|STOPPED) ", screen()):
                # Keep the lab busy: n opens the New-trial dialog on the same trial, ctrl+s starts it.
                _tmux("send-keys", "-t", name, "n")
                deadline = time.monotonic() + 10
                while "New trial:" not in screen() and time.monotonic() < deadline:
                    time.sleep(0.05)
                time.sleep(0.3)
                _tmux("send-keys", "-t", name, "C-s")
                deadline = time.monotonic() + 20
                while not re.search(r"RUNNING[\s\S]*step +[3-9] ", screen()) and time.monotonic() < deadline:
                    time.sleep(0.05)
            want = "raw: on" if i % 2 == 0 else "raw: off"
            running.append("RUNNING" in screen())
            t0 = time.perf_counter()
            _tmux("send-keys", "-t", name, "r")
            seen = None
            while time.perf_counter() - t0 < 5.0:
                if want in screen():
                    seen = time.perf_counter()
                    break
                # Each capture starts a tmux client; polling flat out would take the CPU the
                # console needs (the figure gains up to this much).
                time.sleep(POLL_S)
            if seen is None:
                errors.append(f"press {i}: {want!r} never shown")
            else:
                latencies.append(seen - t0)
                during.append(running[-1])
        final = screen()
        m = re.search(r"lab time +([\d.]+) s", final)
        _tmux("send-keys", "-t", name, "q")
    finally:
        time.sleep(0.5)
        _tmux("kill-session", "-t", name)
        os.unlink(config.name)
    return {**_summary(latencies), "while_running": _summary([x for x, r in zip(latencies, during) if r]), "presses": args.presses,
            "presses_while_running": sum(running), "capture_pane_p50_ms": round(statistics.median(captures) * 1000, 2) if captures else None,
            "errors": errors, "lab_time_s_at_end": float(m.group(1)) if m else None}


def run(args: argparse.Namespace) -> dict[str, Any]:
    cols, rows = (int(x) for x in args.size.lower().split("x"))
    os.environ.setdefault("MUJOCO_GL", "egl")
    figures: dict[str, Any] = {"key": "r (raw output on/off)", "lab": args.lab, "speed": f"{args.speed:g}x", "target_ms": TARGET_MS, "size": f"{cols}x{rows}", "cpus": os.cpu_count(),
                               "load_average_1min_before": round(os.getloadavg()[0], 2)}
    if args.terminal in ("inprocess", "both"):
        figures["inprocess"] = _measure_inprocess(args, (cols, rows))
    if args.terminal in ("tmux", "both"):
        if shutil.which("tmux") is None:
            figures["tmux"] = {"skipped": "tmux is not installed"}
        else:
            figures["tmux"] = _measure_tmux(args, (cols, rows))
    return figures
