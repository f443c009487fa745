"""The independent reader runs bounded: its deadline ends everything it started, its memory
bound ends a runaway, and a well-behaved run is untouched by either."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from recordings.rerun_reader import rerun_cli, run_bounded

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the memory bound and /proc are Linux's")


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    try:
        return "zombie" not in next(line for line in status.read_text().splitlines() if line.startswith("State:"))
    except (OSError, StopIteration):
        return False


@linux
def test_the_deadline_kills_what_the_command_started_too(tmp_path):
    # The `rerun` console script is a Python process that starts the binary: a wrapper like it.
    pid_file = tmp_path / "grandchild.pid"
    wrapper = ("import subprocess, sys; p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); "
               f"open({str(pid_file)!r}, 'w').write(str(p.pid)); p.wait()")
    t0 = time.monotonic()
    run = run_bounded([sys.executable, "-c", wrapper], timeout_s=2.0)
    assert run.timed_out and time.monotonic() - t0 < 20
    grandchild = int(pid_file.read_text())
    for _ in range(50):  # SIGKILL is delivered at once; reaping by init may lag a little
        if not _alive(grandchild):
            break
        time.sleep(0.1)
    assert not _alive(grandchild)


@linux
def test_the_memory_bound_ends_a_runaway_and_spares_a_modest_run():
    bound = 1 << 30
    runaway = run_bounded([sys.executable, "-c", "x = bytearray(3 << 30)"], timeout_s=30.0, memory_bytes=bound)
    assert not runaway.timed_out and runaway.returncode != 0 and "MemoryError" in runaway.output
    modest = run_bounded([sys.executable, "-c", "x = bytearray(100 << 20); print('ok')"], timeout_s=30.0, memory_bytes=bound)
    assert modest.returncode == 0 and modest.output.strip() == "ok"


def test_the_reader_is_the_binary_not_the_console_script():
    exe = rerun_cli()
    if exe is None:
        pytest.skip("rerun-sdk not installed")
    head = Path(exe).read_bytes()[:2]
    assert head != b"#!", f"{exe} is a script: killing it would leave the binary it starts running"
