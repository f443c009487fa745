"""Running Rerun's own CLI on a file nobody vouches for: bounded, and nothing left behind.

``recordings check`` asks Rerun's independent Rust MCAP reader for its opinion. On some damaged
files that reader never returns and allocates without end (1 kB mutants with a few flipped bits,
found by ``bench fuzz``, grew past 20 GB in a minute and froze a 24 GB machine). So it runs:

- as the binary itself, not the ``rerun`` console script beside Python, which is a Python process
  that starts the binary: killing the script at the deadline left the binary running, orphaned;
- in its own process group, the whole group killed at the deadline;
- under a resident-memory bound (Linux: the group's resident set, read from /proc every
  ``POLL_S``): past it the group is killed, which ``check`` reports as the reader failing on the
  file. (An address-space limit was tried first: the reader maps the file and reserves address
  space unevenly, and a valid 200 MB recording failed under 1.4 GB while passing under 1.0 GB.)
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

#: The reader's resident-memory bound, bytes, before the file's own share (``memory_bound``): it
#: checks a valid recording in ~25 MB beyond the file's size (31 MB for a 7 MB trial, 124 MB for
#: 96 MB); the runaway passes this in under 2 s.
READER_MEMORY_BYTES = 512 << 20
#: How often the reader's memory is looked at, s (the runaway grows by ~0.3 GB a second; a look at
#: /proc costs a few ms).
POLL_S = 0.1


@dataclass(frozen=True)
class ReaderRun:
    """How a bounded run of the CLI ended: its exit status (negative: the signal that ended it),
    its output, and whether the deadline or the memory bound ended it."""

    returncode: int
    output: str
    timed_out: bool = False
    over_memory: bool = False


def memory_bound(path: Path) -> int:
    """The bound for reading ``path``: the base and twice the file (the reader maps it)."""
    return READER_MEMORY_BYTES + 2 * path.stat().st_size


def rerun_cli() -> str | None:
    """The ``rerun`` binary that ships with rerun-sdk (in its ``rerun_cli`` package), else a
    ``rerun`` beside this Python or on PATH."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        binary = Path(spec.origin).with_name("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if binary.is_file():
            return str(binary)
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else shutil.which("rerun")


def quiet_rerun_env() -> dict[str, str]:
    """Environment for rerun subprocesses: no analytics."""
    return {**os.environ, "RERUN_ANALYTICS": "0"}


def run_bounded(argv: list[str], timeout_s: float, memory_bytes: int = READER_MEMORY_BYTES) -> ReaderRun:
    """Run ``argv`` (the CLI and its arguments) with ``timeout_s`` to finish and
    ``memory_bytes`` of resident memory at most (its process group's, where /proc tells); at
    either limit the whole group is killed. ``OSError`` when it cannot be started."""
    posix = os.name == "posix"
    with tempfile.TemporaryFile() as out:  # a file, not a pipe: nothing to drain while polling
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, env=quiet_rerun_env(),
                                start_new_session=posix)
        deadline = time.monotonic() + timeout_s
        timed_out = over = False
        try:
            while proc.poll() is None:
                if time.monotonic() > deadline:
                    timed_out = True
                elif _group_rss(proc.pid) > memory_bytes:
                    over = True
                if timed_out or over:
                    _kill_group(proc)
                    proc.wait()
                    break
                time.sleep(POLL_S)
        except BaseException:
            _kill_group(proc)  # interrupted (ctrl+c): the reader goes with us
            proc.wait()
            raise
        out.seek(0)
        text = out.read().decode(errors="replace")
    return ReaderRun(proc.returncode, text, timed_out=timed_out, over_memory=over)


def _group_rss(pgid: int) -> int:
    """Resident bytes of the processes in process group ``pgid`` (0 where /proc is absent)."""
    page = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096
    total = 0
    try:
        entries = os.listdir("/proc")
    except OSError:
        return 0
    for name in entries:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                stat = f.read()
            # The fields after the command (which may hold spaces) start after its last ')'.
            fields = stat[stat.rindex(b")") + 2 :].split()
            if int(fields[2]) != pgid:  # state, ppid, pgrp
                continue
            with open(f"/proc/{name}/statm", "rb") as f:
                total += int(f.read().split()[1]) * page
        except (OSError, ValueError, IndexError):
            continue  # it exited meanwhile
    return total


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    try:
        if os.name == "posix":
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.kill()
    except (ProcessLookupError, PermissionError):
        pass
