"""Kill -9 a recording trial at random moments; count acknowledged events lost after recovery."""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

NAME = "recording_crash"
HELP = "kill -9 a recorder N times at random moments, recover each file, count acknowledged events lost"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--kills", type=int, default=50, help="number of killed recorder runs")
    parser.add_argument("--steps", type=int, default=12, help="trial steps per run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    parser.add_argument("--durability", choices=["process", "power"], default="process", help="process: each event handed to the OS (survives kill -9; default); power: also fsync-ed")
    parser.add_argument("--keep", metavar="DIR", help="keep the killed and recovered files here")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from recordings import read_events, recover

    rng = random.Random(args.seed)
    workdir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="recording_crash_"))
    workdir.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONUNBUFFERED": "1",
           "PYTHONPATH": str(Path(__file__).resolve().parents[2]) + os.pathsep
           + os.environ.get("PYTHONPATH", "")}
    totals = {"files": 0, "kills": 0, "finished_before_kill": 0, "acknowledged": 0,
              "recovered": 0, "acknowledged_lost": 0, "unacknowledged_recovered": 0,
              "recover_errors": 0}
    for i in range(args.kills):
        out = workdir / f"killed_{i:03d}.mcap"
        # Kill after a random wall delay: lands in start-up, metadata, image or sensor writes.
        delay = rng.uniform(0.0, 1.2)
        proc = subprocess.Popen(
            [sys.executable, "-m", "recordings.synthetic", str(out), "--steps", str(args.steps),
             "--seed", str(i), "--durability", args.durability],
            stdout=subprocess.PIPE, env=env)
        os.set_blocking(proc.stdout.fileno(), False)
        buf = b""
        deadline = time.monotonic() + delay
        while time.monotonic() < deadline and proc.poll() is None:
            buf += _read_available(proc)
            time.sleep(0.001)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        buf += _read_available(proc)
        proc.stdout.close()
        totals["kills"] += 1
        acked = [int(l.split()[1]) for l in buf.decode().splitlines() if l.startswith("ack ")]
        if b"done" in buf:
            totals["finished_before_kill"] += 1
        if not out.exists() or out.stat().st_size < 8:
            # Killed before the magic reached the disk: nothing can have been acknowledged.
            totals["acknowledged_lost"] += len(acked)
            totals["acknowledged"] += len(acked)
            continue
        totals["files"] += 1
        fixed = workdir / f"recovered_{i:03d}.mcap"
        try:
            recover(out, fixed)
            got = {e["seq"] for e in read_events(fixed)}
        except Exception:  # noqa: BLE001 - a benchmark counts failures, it does not stop on them
            totals["recover_errors"] += 1
            got = set()
        totals["acknowledged"] += len(acked)
        totals["recovered"] += len(got)
        totals["acknowledged_lost"] += len(set(acked) - got)
        totals["unacknowledged_recovered"] += len(got - set(acked))
    if args.keep:
        totals["workdir"] = str(workdir)
    else:
        import shutil

        shutil.rmtree(workdir, ignore_errors=True)
    return totals


def _read_available(proc: subprocess.Popen) -> bytes:
    try:
        return proc.stdout.read() or b""
    except (BlockingIOError, ValueError):
        return b""
