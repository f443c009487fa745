"""Writing events and reading them back: the dicts, the metadata, the replay API."""

from __future__ import annotations

import math

import pytest

from recordings import (Recording, RecordingError, RecordingWriter, events_for_steps, read_events,
                        recording_info)


def test_read_events_returns_the_written_dicts_in_seq_order(recording, trial_events):
    path, _ = recording
    assert list(read_events(path)) == trial_events


def test_read_events_filters_by_type(recording, trial_events):
    path, _ = recording
    sensors = list(read_events(path, types=["sensor"]))
    assert sensors == [e for e in trial_events if e["type"] == "sensor"]


def test_info_names_trial_profile_versions_and_attachments(recording, trial_events):
    path, _ = recording
    info = recording_info(path)
    assert info["complete"] is True
    assert (info["trial_id"], info["lab_profile_id"]) == ("ph-s1-test", "lab-a")
    meta = info["metadata"]["labevolver.recording"]
    assert meta["version.mcap"] and meta["version.python"] and meta["seed"] == "1"
    assert set(info["attachments"]) == {"scene.xml", "run_config.json"}
    assert info["events"] == len(trial_events)
    assert info["seq"] == [0, len(trial_events) - 1]
    assert info["t_lab"] == [trial_events[0]["t_lab"], max(e["t_lab"] for e in trial_events)]
    assert info["topics"]["/events/sensor"]["messages"] == sum(
        e["type"] == "sensor" for e in trial_events)


def test_events_for_steps_returns_exactly_that_step_range(recording, trial_events):
    path, _ = recording
    got = list(events_for_steps(path, 1, 1))
    assert got and got == [e for e in trial_events if e["step"] == 1]


def test_seek_starts_at_first_event_at_or_after_lab_time(recording, trial_events):
    rec = Recording(recording[0])
    t = trial_events[len(trial_events) // 2]["t_lab"]
    first = next(rec.seek(t))
    assert first == next(e for e in trial_events if e["t_lab"] >= t)


def test_frames_decode_to_images_of_the_recorded_size(recording, trial_events):
    frames = list(Recording(recording[0]).frames())
    assert len(frames) == sum(e["type"] == "camera" for e in trial_events)
    assert frames[0].rgb().shape == (48, 64, 3)
    assert frames[0].depth_mm().shape == (48, 64)


def test_recording_of_missing_file_says_no_such_recording(tmp_path):
    with pytest.raises(RecordingError, match="no such recording"):
        Recording(tmp_path / "absent.mcap")


def test_reading_a_non_mcap_file_says_so(tmp_path):
    bogus = tmp_path / "notes.mcap"
    bogus.write_text("hello")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        list(read_events(bogus))


def test_write_rejects_an_event_without_seq(tmp_path):
    with RecordingWriter(tmp_path / "x.mcap") as writer:
        with pytest.raises(RecordingError, match="missing 'seq'"):
            writer.write({"type": "log", "trial_id": "t", "step": 0, "t_lab": 0.0,
                          "t_wall": 1.0, "data": {}})


def test_write_rejects_nan_with_a_remedy(tmp_path):
    with RecordingWriter(tmp_path / "x.mcap") as writer:
        with pytest.raises(RecordingError, match="NaN to None"):
            writer.write({"type": "sensor", "trial_id": "t", "seq": 0, "step": 0, "t_lab": 0.0,
                          "t_wall": 1.0, "data": {"ph": math.nan}})


def test_write_after_close_is_an_error(tmp_path):
    writer = RecordingWriter(tmp_path / "x.mcap")
    writer.close()
    with pytest.raises(RecordingError, match="closed"):
        writer.write({"type": "log", "trial_id": "t", "seq": 0, "step": 0, "t_lab": 0.0,
                      "t_wall": 1.0, "data": {}})
