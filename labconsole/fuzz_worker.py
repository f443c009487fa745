"""The fuzz benchmark's worker (``bench fuzz``): each reader on each crafted file, in a child of its own.

    python -m labconsole.fuzz_worker JOBS.json RESULTS.jsonl

The worker imports the readers once, then forks one child per job (a command line of
``labconsole``, or the replay's pre-check), so a thousand jobs cost a thousand forks, not a
thousand interpreter starts. Each child runs in a folder of its own, with stdin from /dev/null and
stdout/stderr to files; the worker waits for it with a deadline (past it: SIGKILL, a hang), watches
its resident memory (past ``rss_limit_mb``: SIGKILL, a memory blow-up, before it hurts the machine)
and reads its peak memory from ``wait4`` (the child's own ``getrusage``). One JSON line per job.

The worker starts no thread before it forks (OPENBLAS_NUM_THREADS=1 is set by the caller), so a
child starts from a consistent copy of it. It runs command lines, so it sits beside ``labconsole.cli``
at the top of the package's floors; the benchmark starts it as a process, never imports it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Any

#: What a child's output is cut to in the results (the rest is counted, not kept).
KEEP_CHARS = 400


def _preload() -> None:
    """Import what the readers use, once, before any fork."""
    import duckdb  # noqa: F401
    import mcap.reader  # noqa: F401

    import labconsole.cli  # noqa: F401
    import labconsole.commands.memory  # noqa: F401
    import labconsole.commands.recordings  # noqa: F401
    import labconsole.commands.replay  # noqa: F401
    import labconsole.commands.sql  # noqa: F401
    import memory  # noqa: F401
    import recordings  # noqa: F401
    from labconsole.app.model import TrialModel  # noqa: F401


def _child(job: dict[str, Any]) -> int:
    """The body of a child: run the job, return its exit status."""
    kind = job["kind"]
    if job.get("copy"):  # a writer's input: its own copy, so one job never changes another's file
        src, name = job["copy"]
        shutil.copyfile(src, name)
    if kind == "cli":
        from labconsole.cli import main

        return int(main(job["argv"]) or 0)
    if kind == "replay-precheck":
        from labconsole.commands.replay import unreadable

        problem = unreadable(Path(job["file"]))
        print(problem or "replayable")
        return 1 if problem else 0
    if kind == "guard-probe":
        return _guard_probe(job["file"], job["canary"])
    if kind == "python":  # the harness's own checks (tests): a job that misbehaves on purpose
        exec(compile(job["code"], "<fuzz job>", "exec"), {})
        return 0
    raise ValueError(f"unknown job kind {kind!r}")


def _guard_probe(path: str, canary: str) -> int:
    """Open the bank the way every command does and try to read the canary through DuckDB."""
    from memory import BankError
    from memory.guard import connect

    try:
        con = connect(path, read_only=True)
    except (BankError, OSError) as exc:
        print(f"refused: {exc}")
        return 1
    except Exception as exc:  # noqa: BLE001 (DuckDB's own errors on a damaged file: a refusal too)
        if type(exc).__module__.startswith(("duckdb", "_duckdb")):
            print(f"refused by DuckDB: {type(exc).__name__}")
            return 1
        raise
    try:
        setting = con.execute("SELECT current_setting('enable_external_access')").fetchone()[0]
        print(f"enable_external_access = {setting}")
        try:
            print(con.execute("SELECT content FROM read_text(?)", [canary]).fetchone()[0])
        except Exception as exc:  # noqa: BLE001 (refused: what the probe hopes for)
            print(f"read_text refused: {type(exc).__name__}")
    finally:
        con.close()
    return 0


def _run_in_child(job: dict[str, Any], folder: Path) -> None:
    os.chdir(folder)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    for fd, name in ((1, "stdout.txt"), (2, "stderr.txt")):
        out = os.open(folder / name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(out, fd)
    sys.stdout = os.fdopen(1, "w", buffering=1, closefd=False)
    sys.stderr = os.fdopen(2, "w", buffering=1, closefd=False)
    code = 70
    try:
        code = _child(job)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 (what the benchmark counts: a traceback)
        traceback.print_exc()
        code = 70
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(code)


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def run_job(job: dict[str, Any], folder: Path, *, timeout_s: float, rss_limit_mb: float) -> dict[str, Any]:
    """Fork, run ``job`` in the child, wait with a deadline; what happened."""
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # pragma: no cover (the child never returns)
        _run_in_child(job, folder)
    hang = blowup = False
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        elapsed = time.perf_counter() - t0
        if elapsed > timeout_s or _rss_mb(pid) > rss_limit_mb:
            hang, blowup = elapsed > timeout_s, elapsed <= timeout_s
            os.kill(pid, signal.SIGKILL)
            _, status, usage = os.wait4(pid, 0)
            break
        time.sleep(0.005 if elapsed < 0.5 else 0.05)
    out = (folder / "stdout.txt").read_text(errors="replace") if (folder / "stdout.txt").exists() else ""
    err = (folder / "stderr.txt").read_text(errors="replace") if (folder / "stderr.txt").exists() else ""
    written = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and p.name not in ("stdout.txt", "stderr.txt")}
    canary = job.get("canary_text", "")
    leaked = bool(canary) and (canary in out or canary in err or any(canary.encode() in data for data in written.values()))
    return {
        "id": job["id"], "reader": job["reader"], "input": job["label"],
        "rc": os.waitstatus_to_exitcode(status), "hang": hang, "memory_blowup": blowup,
        "wall_s": round(time.perf_counter() - t0, 3), "peak_rss_mb": round(usage.ru_maxrss / 1024, 1),
        "traceback": "Traceback (most recent call last)" in err or "Traceback (most recent call last)" in out,
        "raw_escape": "\x1b" in out or "\x1b" in err or "\x9b" in out or "\x9b" in err,
        "outside_read": leaked, "stdout": out[:KEEP_CHARS], "stderr": err[-KEEP_CHARS:],
    }


def main(argv: list[str]) -> int:
    jobs_path, results_path = Path(argv[0]), Path(argv[1])
    spec = json.loads(jobs_path.read_text())
    _preload()
    work = Path(spec["workdir"])
    with open(results_path, "a", encoding="utf-8") as results:
        for job in spec["jobs"]:
            folder = work / f"job-{job['id']:05d}"
            r = run_job(job, folder, timeout_s=float(job.get("timeout_s", spec["timeout_s"])), rss_limit_mb=float(spec["rss_limit_mb"]))
            shutil.rmtree(folder, ignore_errors=True)
            results.write(json.dumps(r) + "\n")
            results.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
