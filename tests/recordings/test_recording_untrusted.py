"""A recording is untrusted input: crafted files with valid checksums get a clear error (or a
report), never a traceback, never unbounded memory or time; outputs are written safely."""

from __future__ import annotations

import io
import os
import resource
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from labconsole.benchmarks._crafted_files import BODIES, _mcap_attacks, _stream, crafted_recordings, write_mcap
from labconsole.cli import main
from labconsole.commands.replay import unreadable

REPO = Path(__file__).resolve().parents[2]


def _cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def _every_reader(path: Path, tmp: Path) -> dict[str, tuple[int, str, str]]:
    return {
        "info": _cli("recordings", "info", str(path)),
        "info --json": _cli("recordings", "info", "--json", str(path)),
        "check": _cli("recordings", "check", "--no-rerun", str(path)),
        "recover": _cli("recordings", "recover", str(path), "-o", str(tmp / f"{path.stem}-rec.mcap")),
        "export-rerun": _cli("recordings", "export-rerun", str(path), "-o", str(tmp / f"{path.stem}.rrd")),
    }


@pytest.fixture(scope="module")
def crafted(tmp_path_factory) -> list[tuple[str, Path]]:
    return crafted_recordings(tmp_path_factory.mktemp("crafted"), count=len(BODIES) + len(_mcap_attacks()) + 30, seed=3)


def test_every_reader_answers_a_crafted_recording_without_a_traceback_or_raw_escapes(crafted, tmp_path):
    for name, path in crafted:
        results = _every_reader(path, tmp_path)  # a traceback would raise out of main here
        for command, (rc, out, err) in results.items():
            assert rc in (0, 1), (name, command, rc, err)
            assert "\x1b" not in out + err and "\x07" not in out + err, (name, command)
            if rc == 1 and command != "check" and command != "recover":
                assert err.strip(), (name, command)
        unreadable(path)
        assert not [p for p in tmp_path.iterdir() if ".partial" in p.name], name  # no partial output left


def test_the_replay_precheck_refuses_what_the_reader_would_not_parse(tmp_path):
    for name in ("null", "string seq", "NaN lab time", "deep nesting 100k", "sensor ph is text", "state A is a list"):
        path = write_mcap(tmp_path / "r.mcap", _stream(BODIES[name]))
        assert unreadable(path), name
        path.unlink()
    good = write_mcap(tmp_path / "good.mcap", _stream())
    assert unreadable(good) is None


def test_recover_with_seqs_0_and_2_to_the_32_stays_small_and_counts_the_gap(tmp_path):
    path = _mcap_attacks()["seq 0 and 2^32-1"](tmp_path / "gap.mcap")
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rc, out, err = _cli("recordings", "recover", str(path), "-o", str(tmp_path / "out.mcap"))
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert rc == 0 and f"{2**32 - 2} missing" in out, out + err
    assert grown_mb < 100


def test_a_fifo_is_refused_by_every_reader_at_once(tmp_path):
    fifo = tmp_path / "x.mcap"
    os.mkfifo(fifo)
    code = ("import sys; from labconsole.cli import main; "
            "sys.exit(max(main(a) for a in (['recordings','info',sys.argv[1]], ['recordings','check','--no-rerun',sys.argv[1]], "
            "['recordings','recover',sys.argv[1],'-o',sys.argv[1]+'.out'], ['recordings','export-rerun',sys.argv[1],'-o',sys.argv[1]+'.rrd'], "
            "['replay',sys.argv[1]])))")
    proc = subprocess.run([sys.executable, "-c", code, str(fifo)], capture_output=True, text=True, timeout=120, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode in (1, 2) and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.count("not a regular file") + proc.stderr.count("no such file") >= 4, proc.stderr


def test_info_escapes_control_characters_from_the_file(tmp_path):
    path = _mcap_attacks()["metadata with escapes"](tmp_path / "esc.mcap")
    rc, out, _ = _cli("recordings", "info", str(path))
    assert rc == 0 and "\x1b" not in out and "\\x1b]0;pwned\\x07" in out


@pytest.fixture
def recording(tmp_path) -> Path:
    return write_mcap(tmp_path / "in.mcap", _stream())


@pytest.mark.parametrize("command", ["recover", "export-rerun"])
def test_an_output_onto_the_input_is_refused_and_the_input_kept(command, recording, tmp_path):
    before = recording.read_bytes()
    link = tmp_path / "alias.mcap"
    link.symlink_to(recording)
    for out in (recording, link):
        rc, _, err = _cli("recordings", command, str(recording), "-o", str(out), "--force")
        assert rc == 1 and "also an input" in err, err
    assert recording.read_bytes() == before


@pytest.mark.parametrize("command", ["recover", "export-rerun"])
def test_an_output_through_a_symlink_or_over_a_file_needs_asking(command, recording, tmp_path):
    outside = tmp_path / "elsewhere.txt"
    outside.write_text("keep me\n")
    link = tmp_path / "out.link"
    link.symlink_to(outside)
    rc, _, err = _cli("recordings", command, str(recording), "-o", str(link), "--force")
    assert rc == 1 and "symbolic link" in err and outside.read_text() == "keep me\n"
    existing = tmp_path / "existing.out"
    existing.write_text("old\n")
    rc, _, err = _cli("recordings", command, str(recording), "-o", str(existing))
    assert rc == 1 and "--force" in err and existing.read_text() == "old\n"
    rc, _, err = _cli("recordings", command, str(recording), "-o", str(existing), "--force")  # the near case: asked for
    assert rc == 0, err
    assert existing.read_bytes() != b"old\n"


def test_a_failed_export_leaves_no_partial_file(tmp_path):
    path = write_mcap(tmp_path / "bad.mcap", _stream(BODIES["state poses wrong"]) + [("/events/sensor", BODIES["string seq"], 9)])
    rc, _, err = _cli("recordings", "export-rerun", str(path), "-o", str(tmp_path / "out.rrd"))
    assert rc == 1 and err.strip()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mcap"]


def test_check_bounds_the_independent_reader_it_runs(tmp_path, monkeypatch):
    # Found by `bench fuzz`: `rerun mcap check` never returns on this 1 kB mutant (seed 0, mutant
    # 29, a few flipped bits) and allocates without end; `recordings check` waited 120 s, then
    # raised TimeoutExpired. Then the deadline killed only the `rerun` console script: the binary
    # it had started ran on, orphaned, past 20 GB (the test suite's machine froze for a minute).
    import time

    from recordings import check as check_module

    files = dict(crafted_recordings(tmp_path / "crafted", count=200, seed=0))
    path = files["mutant 29: flip"]
    monkeypatch.setattr(check_module, "RERUN_CHECK_BASE_S", 3.0)
    t0 = time.monotonic()
    rc, out, err = _cli("recordings", "check", str(path))
    assert time.monotonic() - t0 < 60
    assert rc == 1 and ("did not finish" in out + err or "memory bound" in out + err), out + err
    assert _processes_reading(path) == [], "a reader of the file is still running"


def _processes_reading(path: Path) -> list[str]:
    """Command lines of live processes that name ``path`` (Linux /proc; elsewhere none known)."""
    found = []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = next((line for line in (proc / "status").read_text().splitlines() if line.startswith("State:")), "")
        except OSError:
            continue
        if str(path) in cmdline and "zombie" not in state:
            found.append(cmdline)
    return found
