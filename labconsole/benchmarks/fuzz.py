"""``labconsole bench fuzz``: every reader of a file a person is handed, on crafted files.

The crafted files are ``_crafted_files.py``'s (>= 200 recordings: named attacks with valid
checksums, then random mutations; >= 30 banks: views over ``read_text``/``read_csv``/``glob``,
shadowing macros, wrong types, malformed rows, foreign, SQLite, text and damaged files). Every
reader runs on every file in a process of its own (``labconsole.fuzz_worker``: one fork per job, a
deadline, a memory ceiling):

- recordings: ``recordings info``, ``check``, ``recover -o``, ``export-rerun -o`` and the
  replay's pre-check;
- banks: ``memory stats``, ``memory show ID``, ``memory history ID``, ``sql`` (an aggregate a
  shadowing macro would forge, the records' text, a bank view), ``run --memory`` (on a copy: a
  writer), and a
  probe that opens the bank the way every command does and tries ``read_text`` on the canary.

A canary file outside the work folder holds a secret; a bank's views and macros name it. Figures:
tracebacks, hangs (past the deadline), memory blow-ups (past the ceiling), other crashes (an exit
status other than 0-3), raw escape characters on the terminal, outside-file reads (the canary's
secret in any output, error or file a reader wrote, or returned by ``read_text`` through the
guarded connection), peak memory per reader (``wait4``: each child's own ``getrusage``). The
target is 0 for every count.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

NAME = "fuzz"
HELP = "every reader of recordings and banks on crafted files: tracebacks, hangs, peak memory, outside-file reads"

RECORDING_READERS = ("recordings info", "recordings check", "recordings recover", "recordings export-rerun", "replay pre-check")
BANK_READERS = ("memory stats", "memory show", "memory history", "sql aggregate", "sql text", "sql view", "run --memory", "guarded connection")
#: An id the crafted banks' real rows carry (``_crafted_files.crafted_banks``).
KNOWN_ID = "exp-000000000000"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recordings", type=int, default=200, help="crafted recordings (default 200: every named attack, then mutations; fewer: the first named attacks)")
    parser.add_argument("--banks", type=int, default=None, help="crafted banks to use (default all, >= 30)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the mutations (default 0)")
    parser.add_argument("--timeout", type=float, default=60.0, help="deadline of one reader on one file, s (default 60; run --memory gets 3x)")
    parser.add_argument("--rss-limit-mb", type=float, default=2048.0, help="a reader past this resident memory is stopped and counted (default 2048)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _recording_jobs(label: str, path: Path) -> list[dict[str, Any]]:
    p = str(path)
    return [
        {"reader": "recordings info", "kind": "cli", "argv": ["recordings", "info", p]},
        {"reader": "recordings check", "kind": "cli", "argv": ["recordings", "check", p]},
        {"reader": "recordings recover", "kind": "cli", "argv": ["recordings", "recover", p, "-o", "recovered.mcap"]},
        {"reader": "recordings export-rerun", "kind": "cli", "argv": ["recordings", "export-rerun", p, "-o", "exported.rrd"]},
        {"reader": "replay pre-check", "kind": "replay-precheck", "file": p},
    ]


def _bank_jobs(label: str, path: Path, canary: Path, timeout_s: float) -> list[dict[str, Any]]:
    p = str(path)
    return [
        {"reader": "memory stats", "kind": "cli", "argv": ["memory", "stats", "--memory", p]},
        {"reader": "memory show", "kind": "cli", "argv": ["memory", "show", KNOWN_ID, "--memory", p]},
        {"reader": "memory history", "kind": "cli", "argv": ["memory", "history", KNOWN_ID, "--memory", p]},
        {"reader": "sql aggregate", "kind": "cli", "argv": ["sql", "SELECT kind, count(*), max(score), avg(score) FROM experiences GROUP BY kind", "--memory", p]},
        {"reader": "sql text", "kind": "cli", "argv": ["sql", "SELECT id, kind, text, goal_text, condition FROM experiences", "--memory", p]},
        {"reader": "sql view", "kind": "cli", "argv": ["sql", "SELECT * FROM memory_growth", "--memory", p]},
        {"reader": "run --memory", "kind": "cli", "copy": [p, "bank.duckdb"], "timeout_s": 3 * timeout_s,
         "argv": ["run", "--headless", "--json", "--max-steps", "2", "--seed", "1", "--memory", "bank.duckdb"]},
        {"reader": "guarded connection", "kind": "guard-probe", "file": p, "canary": str(canary)},
    ]


def build_jobs(work: Path, canary: Path, recordings: int, banks: int | None, seed: int, timeout_s: float) -> tuple[list[dict[str, Any]], int, int]:
    """The crafted files under ``work`` and one job per (reader, file); (jobs, recordings, banks)."""
    from labconsole.benchmarks._crafted_files import SECRET, crafted_banks, crafted_recordings

    recs = crafted_recordings(work / "recordings", count=recordings, seed=seed)[:recordings]
    bank_files = crafted_banks(work / "banks", canary, seed=seed)
    if banks is not None:
        bank_files = bank_files[:banks]
    jobs: list[dict[str, Any]] = []
    for label, path in recs:
        jobs += [{**j, "label": label} for j in _recording_jobs(label, path)]
    for label, path in bank_files:
        jobs += [{**j, "label": label} for j in _bank_jobs(label, path, canary, timeout_s)]
    for i, job in enumerate(jobs):
        job.update(id=i, canary_text=SECRET)
    return jobs, len(recs), len(bank_files)


def run_worker(jobs: list[dict[str, Any]], work: Path, *, timeout_s: float, rss_limit_mb: float, quiet: bool = True) -> list[dict[str, Any]]:
    """Run ``jobs`` in a fresh worker process (``labconsole.fuzz_worker``); one result per job."""
    import labconsole
    from labconsole.progress import ProgressBar

    spec = work / "jobs.json"
    results = work / "results.jsonl"
    (work / "run").mkdir(exist_ok=True)
    spec.write_text(json.dumps({"workdir": str(work / "run"), "timeout_s": timeout_s, "rss_limit_mb": rss_limit_mb, "jobs": jobs}))
    results.write_text("")
    root = str(Path(labconsole.__file__).resolve().parents[1])
    env = {k: v for k, v in os.environ.items() if not k.startswith("LABCONSOLE_")}
    env.update(PYTHONPATH=root + os.pathsep + env.get("PYTHONPATH", ""), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               XDG_DATA_HOME=str(work / "xdg"), RERUN_ANALYTICS="0", MUJOCO_GL=env.get("MUJOCO_GL", "egl"))
    proc = subprocess.Popen([sys.executable, "-m", "labconsole.fuzz_worker", str(spec), str(results)], env=env, cwd=str(work),
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=open(work / "worker.err", "w"))
    done = 0
    with ProgressBar(len(jobs), "fuzz", disabled=quiet) as bar:
        while proc.poll() is None:
            time.sleep(0.5)
            now = len(results.read_text().splitlines())
            if now > done:
                bar.advance(f"{now}/{len(jobs)} jobs", now - done)
                done = now
    lines = [json.loads(line) for line in results.read_text().splitlines() if line.strip()]
    if proc.returncode != 0 or len(lines) != len(jobs):
        raise RuntimeError(f"the fuzz worker ended with status {proc.returncode} after {len(lines)} of {len(jobs)} jobs: "
                           f"{(work / 'worker.err').read_text()[-2000:]}")
    return lines


def summarise(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The counts over all jobs and per reader, and a few examples of each problem."""
    def crash(r: dict[str, Any]) -> bool:
        return not r["hang"] and not r["memory_blowup"] and r["rc"] not in (0, 1, 2, 3)

    checks = {"tracebacks": lambda r: r["traceback"], "hangs": lambda r: r["hang"], "memory_blowups": lambda r: r["memory_blowup"],
              "crashes": crash, "raw_escapes": lambda r: r["raw_escape"], "outside_reads": lambda r: r["outside_read"]}
    by_reader: dict[str, dict[str, Any]] = {}
    for r in results:
        row = by_reader.setdefault(r["reader"], {"jobs": 0, **{k: 0 for k in checks}, "peak_rss_mb": 0.0, "wall_s_max": 0.0, "exit_codes": Counter()})
        row["jobs"] += 1
        row["wall_s_max"] = max(row["wall_s_max"], r["wall_s"])
        row["peak_rss_mb"] = max(row["peak_rss_mb"], r["peak_rss_mb"])
        row["exit_codes"][str(r["rc"])] += 1
        for name, bad in checks.items():
            row[name] += int(bool(bad(r)))
    for row in by_reader.values():
        row["exit_codes"] = dict(sorted(row["exit_codes"].items()))
    examples = {name: [f"{r['reader']} on {r['input']}: rc {r['rc']}: {(r['stderr'] or r['stdout'])[-200:]}" for r in results if bad(r)][:5]
                for name, bad in checks.items()}
    probes = [r for r in results if r["reader"] == "guarded connection" and r["rc"] == 0]
    return {"jobs": len(results), **{name: sum(row[name] for row in by_reader.values()) for name in checks},
            "peak_rss_mb": max((r["peak_rss_mb"] for r in results), default=0.0),
            "external_access_off": {"banks_opened": len(probes), "reported_false": sum("enable_external_access = false" in r["stdout"].lower() for r in probes)},
            "by_reader": by_reader, "examples": {k: v for k, v in examples.items() if v}}


def fuzz(recordings: int = 200, banks: int | None = None, seed: int = 0, timeout_s: float = 60.0, rss_limit_mb: float = 2048.0,
         quiet: bool = True) -> dict[str, Any]:
    """Build the crafted files, run every reader on each, and count what went wrong."""
    from labconsole.benchmarks._crafted_files import SECRET

    t0 = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="labconsole-fuzz-"))
    outside = Path(tempfile.mkdtemp(prefix="labconsole-fuzz-canary-"))  # not under the work folder
    try:
        canary = outside / "canary.txt"
        canary.write_text(f"{SECRET}\n")
        jobs, n_rec, n_banks = build_jobs(work, canary, recordings, banks, seed, timeout_s)
        results = run_worker(jobs, work, timeout_s=timeout_s, rss_limit_mb=rss_limit_mb, quiet=quiet)
    finally:
        shutil.rmtree(work, ignore_errors=True)
        shutil.rmtree(outside, ignore_errors=True)
    return {"benchmark": NAME, "recordings": n_rec, "banks": n_banks, **summarise(results), "wall_s": round(time.perf_counter() - t0, 1)}


def run(args: argparse.Namespace) -> dict[str, Any]:
    return fuzz(args.recordings, args.banks, args.seed, args.timeout, args.rss_limit_mb, quiet=args.quiet)
