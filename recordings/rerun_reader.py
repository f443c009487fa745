"""Running Rerun's own CLI on a file nobody vouches for: bounded, and nothing left behind.

``recordings check`` asks Rerun's independent Rust MCAP reader for its opinion. On some damaged
files that reader never returns and allocates without end (a 1 kB mutant with a few flipped bits,
found by ``bench fuzz``, grew past 20 GB in a minute and froze a 24 GB machine). So it runs:

- as the binary itself, not the ``rerun`` console script beside Python, which is a Python process
  that starts the binary: killing the script at the deadline left the binary running, orphaned;
- in its own process group, the whole group killed at the deadline;
- under an address-space bound (``READER_MEMORY_BYTES``; Linux): past it the reader's allocation
  fails and it dies at once, which ``check`` reports as the reader failing on the file.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

#: The reader's address-space bound, bytes: a valid recording of hundreds of MB checks in well
#: under 1 GB (it streams); the runaway reaches this within seconds and dies there.
READER_MEMORY_BYTES = 2 << 30


@dataclass(frozen=True)
class ReaderRun:
    """How a bounded run of the CLI ended: its exit status (negative: the signal that ended it),
    its output, and whether the deadline ended it."""

    returncode: int
    output: str
    timed_out: bool = False

    def died_of(self) -> str | None:
        """The signal's name when a signal ended it (an allocation past the bound aborts)."""
        if self.returncode >= 0 or self.timed_out:
            return None
        try:
            return signal.Signals(-self.returncode).name
        except ValueError:
            return f"signal {-self.returncode}"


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
    """Run ``argv`` (the CLI and its arguments) with ``memory_bytes`` of address space at most
    and ``timeout_s`` to finish; at the deadline its whole process group is killed. ``OSError``
    when it cannot be started."""
    posix = os.name == "posix"
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            errors="replace", env=quiet_rerun_env(), start_new_session=posix)
    _bound_memory(proc.pid, memory_bytes)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        out, _ = proc.communicate()
        return ReaderRun(proc.returncode, out or "", timed_out=True)
    except BaseException:
        _kill_group(proc)  # interrupted (ctrl+c): the reader goes with us
        proc.wait()
        raise
    return ReaderRun(proc.returncode, out or "")


def _bound_memory(pid: int, limit: int) -> None:
    # prlimit on the started child rather than a preexec_fn (unsafe in a threaded caller, and the
    # console is one); the runaway takes seconds to grow, the bound is set microseconds after start.
    if not sys.platform.startswith("linux"):
        return  # elsewhere only the deadline bounds it
    import resource

    try:
        resource.prlimit(pid, resource.RLIMIT_AS, (limit, limit))
    except (OSError, ValueError):
        pass  # it has already exited, or the bound is above the hard limit: the deadline still holds


def _kill_group(proc: subprocess.Popen[str]) -> None:
    try:
        if os.name == "posix":
            os.killpg(proc.pid, signal.SIGKILL)
        else:
            proc.kill()
    except (ProcessLookupError, PermissionError):
        pass
