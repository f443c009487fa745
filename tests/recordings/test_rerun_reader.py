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
    bound = 256 << 20
    grow = "import time\nheld = []\nfor _ in range(64):\n    held.append(b'x' * (16 << 20))\n    time.sleep(0.02)\nprint('grew')"
    runaway = run_bounded([sys.executable, "-c", grow], timeout_s=60.0, memory_bytes=bound)
    assert runaway.over_memory and not runaway.timed_out and "grew" not in runaway.output
    modest = run_bounded([sys.executable, "-c", "x = b'x' * (100 << 20); print('ok')"], timeout_s=60.0, memory_bytes=bound)
    assert modest.returncode == 0 and not modest.over_memory and modest.output.strip() == "ok"


def test_a_valid_recording_larger_than_the_base_bound_is_checked_whole(tmp_path, monkeypatch):
    # The reader maps the file: its bound grows with it. (Under an address-space limit, tried
    # first, a valid 200 MB file failed with "Cannot allocate memory".)
    import os

    from mcap.writer import Writer

    from recordings import rerun_reader

    if rerun_cli() is None:
        pytest.skip("rerun-sdk not installed")
    path = tmp_path / "large.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        channel = writer.register_channel(topic="/blob", message_encoding="raw", schema_id=writer.register_schema(name="raw", encoding="", data=b""))
        blob = os.urandom(1 << 20)
        for i in range(96):
            writer.add_message(channel, log_time=i, publish_time=i, data=blob)
        writer.finish()
    monkeypatch.setattr(rerun_reader, "READER_MEMORY_BYTES", 64 << 20)  # below the file's size
    run = run_bounded([rerun_cli(), "mcap", "check", str(path)], timeout_s=60.0, memory_bytes=rerun_reader.memory_bound(path))
    assert run.returncode == 0 and not run.over_memory, run.output


def test_the_reader_is_the_binary_not_the_console_script():
    exe = rerun_cli()
    if exe is None:
        pytest.skip("rerun-sdk not installed")
    head = Path(exe).read_bytes()[:2]
    assert head != b"#!", f"{exe} is a script: killing it would leave the binary it starts running"


def test_a_failed_check_reports_the_readers_own_error_line_in_plain_text():
    from recordings.check import _reader_error

    styled = ("Error: MCAP summary is missing or corrupt; try reopening it with recovery enabled.\n"
              " ╺━━━━━━━━┅ Backtrace ┅━━━━━━━━╸\n\n 0: \x1b[1mError: not enough bytes in reader\x1b[22m\n"
              "     at src/records.rs:151\n ╺━━━━━━━━━━━━━━━━╸\n")
    assert _reader_error(styled) == "Error: MCAP summary is missing or corrupt; try reopening it with recovery enabled."
    assert _reader_error("thread panicked\n\x1b[1mbad header\x1b[22m\n") == "thread panicked | bad header"
    assert _reader_error("") == "no output"
