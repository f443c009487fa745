"""Recordings kept safe: never overwritten, damage inside skipped with a report, nothing half-written."""

from __future__ import annotations

import struct
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from recordings import RecordingError, RecordingWriter, read_events, recording_info, recover


def _records(data: bytes) -> list[tuple[int, int, int]]:
    """(position, opcode, length) of each top-level record up to the footer."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, length))
        if op == 0x02:
            break
        pos += 9 + length
    return out


def _cli(*args: str, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from labconsole.cli import main; raise SystemExit(main())", *args],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("bit", [0, 7, 20, 40, 63])
def test_a_flipped_bit_in_a_chunk_length_loses_no_event(recording, trial_events, tmp_path, bit):
    path, _ = recording
    data = bytearray(path.read_bytes())
    chunks = [p for p, op, _ in _records(bytes(data)) if op == 0x06]
    victim = chunks[len(chunks) // 2]
    (length,) = struct.unpack_from("<Q", data, victim + 1)
    struct.pack_into("<Q", data, victim + 1, length ^ (1 << bit))
    damaged = tmp_path / "flip.mcap"
    damaged.write_bytes(bytes(data))
    report = recover(damaged, tmp_path / "out.mcap")
    assert report.events == len(trial_events) and not report.missing_seqs
    assert report.resyncs and f"chunk at byte {victim}: record length" in report.resyncs[0]
    assert list(read_events(tmp_path / "out.mcap")) == trial_events


def test_a_flipped_length_of_a_message_index_resynchronises_on_the_next_chunk(recording, trial_events, tmp_path):
    path, _ = recording
    data = bytearray(path.read_bytes())
    records = _records(bytes(data))
    index = [p for p, op, _ in records if op == 0x07][len(records) // 4]
    struct.pack_into("<Q", data, index + 1, struct.unpack_from("<Q", data, index + 1)[0] ^ (1 << 30))
    damaged = tmp_path / "flip.mcap"
    damaged.write_bytes(bytes(data))
    report = recover(damaged, tmp_path / "out.mcap")
    assert report.events == len(trial_events)
    assert any("resynchronised at byte" in r for r in report.resyncs), report.resyncs
    assert "repaired:" in report.summary()


def test_recover_cli_reports_lost_events_and_exits_non_zero(recording, trial_events, tmp_path, subprocess_env):
    path, sizes = recording
    data = bytearray(path.read_bytes())
    victim = next(e["seq"] for e in trial_events[30:] if e["type"] == "sensor")
    data[sizes[victim] - 60] ^= 0xFF  # inside that event's chunk: its CRC fails
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    r = _cli("recordings", "recover", "bad.mcap", "-o", "out.mcap", cwd=tmp_path, env=subprocess_env)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"WARNING: 1 events lost inside the recording (seq {victim})" in r.stdout
    assert len(list(read_events(tmp_path / "out.mcap"))) == len(trial_events) - 1


def test_recover_of_an_intact_or_crash_cut_file_exits_zero(recording, tmp_path, subprocess_env):
    path, sizes = recording
    (tmp_path / "cut.mcap").write_bytes(path.read_bytes()[: sizes[50] + 7])
    r = _cli("recordings", "recover", "cut.mcap", "-o", "out.mcap", cwd=tmp_path, env=subprocess_env)
    assert r.returncode == 0 and "cut short" in r.stdout, r.stdout + r.stderr


@pytest.mark.parametrize("content", [b"garbage\n", b"\x89MCAP0\r\n" + bytes(range(256)) * 40, b""])
def test_recover_on_garbage_fails_and_leaves_no_partial_file(tmp_path, subprocess_env, content):
    (tmp_path / "garbage.mcap").write_bytes(content)
    r = _cli("recordings", "recover", "garbage.mcap", "-o", "out.mcap", cwd=tmp_path, env=subprocess_env)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith("error: ") and ("not an MCAP file" in r.stderr or "empty" in r.stderr or "no event could be recovered" in r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["garbage.mcap"]


def test_a_damaged_header_is_a_clear_non_zero_recovery(recording, trial_events, tmp_path, subprocess_env):
    path, _ = recording
    data = bytearray(path.read_bytes())
    data[9:17] = b"\xff" * 8  # the Header record's length
    (tmp_path / "hdr.mcap").write_bytes(bytes(data))
    r = _cli("recordings", "recover", "hdr.mcap", "-o", "out.mcap", cwd=tmp_path, env=subprocess_env)
    assert r.returncode == 1
    assert "record (opcode 0x01) at byte 8" in r.stdout and "resynchronised" in r.stdout
    assert len(list(read_events(tmp_path / "out.mcap"))) == len(trial_events)


def test_recover_never_replaces_its_output(recording, tmp_path):
    path, _ = recording
    out = tmp_path / "out.mcap"
    out.write_bytes(b"keep me")
    with pytest.raises(RecordingError, match="exists and is not replaced"):
        recover(path, out)
    assert out.read_bytes() == b"keep me"


def test_info_calls_a_closed_file_complete_and_prints_dates(recording, tmp_path, subprocess_env):
    path, sizes = recording
    r = _cli("recordings", "info", str(path), cwd=tmp_path, env=subprocess_env)
    assert "complete, closed normally" in r.stdout and "NOT CLOSED" not in r.stdout
    assert "wall time   2025-12-13 " in r.stdout and " UTC (" in r.stdout  # t_wall0 = 1_765_612_345
    (tmp_path / "cut.mcap").write_bytes(path.read_bytes()[: sizes[40]])
    cut = _cli("recordings", "info", "cut.mcap", cwd=tmp_path, env=subprocess_env)
    assert "NOT CLOSED, cut short before trial.end" in cut.stdout


def test_info_tells_an_unclosed_file_with_every_event_from_a_cut_one(recording, tmp_path):
    path, sizes = recording
    (tmp_path / "unclosed.mcap").write_bytes(path.read_bytes()[: sizes[-1]])  # every event, no summary
    info = recording_info(tmp_path / "unclosed.mcap")
    assert info["ended"] and not info["complete"]
    from labconsole.commands.recordings import _format_info

    assert "all events through trial.end, but not closed" in _format_info(info)


def test_the_writer_never_replaces_a_recording(tmp_path, trial_events):
    path = tmp_path / "r.mcap"
    path.write_bytes(b"first trial")
    with pytest.raises(RecordingError, match="exists and is not replaced"):
        RecordingWriter(path)
    with RecordingWriter(path, if_exists="new_name") as w:
        w.write(trial_events[0])
    assert w.path == tmp_path / "r-2.mcap" and path.read_bytes() == b"first trial"
    with RecordingWriter(path, if_exists="replace") as w:
        w.write(trial_events[0])
    assert w.path == path and path.read_bytes() != b"first trial"


def test_two_writers_starting_on_one_path_at_once_keep_both(tmp_path, trial_events):
    path = tmp_path / "r.mcap"
    barrier, made = threading.Barrier(8), []

    def start() -> None:
        barrier.wait()
        w = RecordingWriter(path, if_exists="new_name")
        w.write(trial_events[0])
        w.close()
        made.append(w.path)

    threads = [threading.Thread(target=start) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(made)) == 8 and all(recording_info(p)["complete"] for p in made)


def test_a_recording_into_a_missing_folder_or_unwritable_place_is_a_recording_error(tmp_path):
    with pytest.raises(RecordingError, match="does not exist"):
        RecordingWriter(tmp_path / "nodir" / "r.mcap")
    with pytest.raises(RecordingError, match="is a folder"):
        RecordingWriter(tmp_path)
