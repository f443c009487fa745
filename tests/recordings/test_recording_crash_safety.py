"""Crash safety: every acknowledged event survives a cut at any byte and a kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from recordings import read_events, recover


def _cut_offsets(size: int, sizes: list[int]) -> list[int]:
    # Both sides of every third acknowledged boundary, plus an even spread of interior cuts
    # (all of them would take ~20 s; this keeps the test under 5 s and still cuts every kind
    # of record: header, metadata, attachments, schemas, channels, chunks, message indexes).
    offsets = {s + d for s in sizes[::3] for d in (-1, 0)} | set(range(0, size, size // 150))
    return sorted(o for o in offsets if 0 <= o <= size)


def test_cut_at_any_byte_keeps_every_event_acknowledged_before_it(
        recording, trial_events, tmp_path):
    path, sizes = recording
    data = path.read_bytes()
    cut_file = tmp_path / "cut.mcap"
    checked = 0
    for cut in _cut_offsets(len(data), sizes):
        if cut < 8:
            continue   # shorter than the magic: not a recording at all (tested in the CLI tests)
        cut_file.write_bytes(data[:cut])
        acknowledged = sum(1 for s in sizes if s <= cut)
        got = list(read_events(cut_file))
        # A prefix of the stream holding every acknowledged event; at most the one event whose
        # write() was in flight (its chunk complete, its message index not yet) comes extra.
        assert got == trial_events[: len(got)], f"cut at byte {cut}: not a prefix"
        assert acknowledged <= len(got) <= acknowledged + 1, f"cut at byte {cut}"
        checked += 1
    assert checked > 250


def test_recover_makes_an_indexed_file_with_every_acknowledged_event(
        recording, trial_events, tmp_path):
    path, sizes = recording
    data = path.read_bytes()
    for cut in (sizes[10] + 5, sizes[len(sizes) // 2], len(data) - 3):
        damaged, fixed = tmp_path / "damaged.mcap", tmp_path / f"fixed-{cut}.mcap"
        damaged.write_bytes(data[:cut])
        report = recover(damaged, fixed)
        acknowledged = sum(1 for s in sizes if s <= cut)
        assert report.events >= acknowledged and not report.missing_seqs
        with open(fixed, "rb") as f:   # the indexed reader needs the summary recover wrote
            reader = make_reader(f)
            assert reader.get_summary() is not None
            attachments = {a.name for a in reader.iter_attachments()}
        assert attachments == {"scene.xml", "run_config.json"}
        assert list(read_events(fixed)) == trial_events[: report.events]


def test_a_corrupted_chunk_is_skipped_by_crc_and_the_rest_recovered(recording, trial_events,
                                                                    tmp_path):
    path, sizes = recording
    data = bytearray(path.read_bytes())
    # A sensor event is one message, so one chunk, ending just before its message index.
    victim = next(e["seq"] for e in trial_events[30:] if e["type"] == "sensor")
    data[sizes[victim] - 60] ^= 0xFF   # inside the chunk's compressed payload
    damaged = tmp_path / "flipped.mcap"
    damaged.write_bytes(bytes(data))
    report = recover(damaged, tmp_path / "fixed.mcap")
    assert report.missing_seqs == [victim]
    assert len(report.chunks_skipped) == 1
    got = [e["seq"] for e in read_events(damaged)]
    assert got == [e["seq"] for e in trial_events if e["seq"] != victim]


def test_python_indexed_reader_refuses_a_truncated_file(recording, tmp_path):
    # The premise of the design: only a streaming scan can read a crashed file.
    path, sizes = recording
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: sizes[50]])
    with open(cut, "rb") as f, pytest.raises(Exception):
        list(make_reader(f).iter_messages())


def test_default_mcap_writer_keeps_unflushed_events_in_memory(tmp_path):
    # The other premise: mcap's default 1 MiB chunk is lost by a kill before finish().
    path = tmp_path / "default.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        channel = writer.register_channel("/events/sensor", "json", 0)
        for seq in range(100):
            writer.add_message(channel, seq, b'{"ph": 7.0}', seq, seq)
        f.flush()
        assert list(read_events(path)) == []   # nothing of the 100 messages is on disk yet


def test_kill_9_loses_no_acknowledged_event(tmp_path, subprocess_env):
    for attempt, wait_acks in enumerate((1, 37, 400)):
        out = tmp_path / f"killed{attempt}.mcap"
        proc = subprocess.Popen([sys.executable, "-m", "recordings.synthetic", str(out),
                                 "--steps", "20", "--seed", str(attempt)],
                                stdout=subprocess.PIPE, text=True, env=subprocess_env)
        acked = -1
        for line in proc.stdout:
            if line.startswith("ack "):
                acked = int(line.split()[1])
                if acked + 1 >= wait_acks:
                    break
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        seqs = [e["seq"] for e in read_events(out)]
        assert seqs[: acked + 1] == list(range(acked + 1)), f"attempt {attempt}"
