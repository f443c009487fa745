"""Our files as other MCAP implementations see them: Foxglove schemas, OpenCV, Rerun, @mcap/core."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from recordings import export_rerun, read_events, recover
from recordings.check import check
from recordings.rerun_reader import rerun_cli

JS_DIR = Path(__file__).parent / "js"


def _topics(path: Path) -> dict[str, str]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}


def test_camera_and_log_topics_use_foxglove_schema_names(recording):
    topics = _topics(recording[0])
    assert topics["/camera/rgb"] == "foxglove.CompressedImage"
    assert topics["/camera/depth"] == "foxglove.RawImage"
    assert topics["/log"] == "foxglove.Log"
    assert topics["/events/sensor"] == "labevolver.event.sensor"


def test_recorded_jpeg_decodes_to_the_source_frame_and_depth_is_exact(tmp_path):
    from recordings import RecordingWriter, Recording

    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:48, 0:64]
    # A smooth scene with a different gradient per channel: an R/B swap would fail the test.
    source = np.stack([xx * 4, yy * 5, 255 - xx * 2], axis=-1).astype(np.uint8)
    source[(xx - 30) ** 2 + (yy - 20) ** 2 < 100] = (200, 220, 255)
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(source, cv2.COLOR_RGB2BGR),
                            [cv2.IMWRITE_JPEG_QUALITY, 95])
    depth = rng.integers(300, 2000, (48, 64)).astype("<u2")
    event = {"type": "camera", "trial_id": "t", "seq": 0, "step": 0, "t_lab": 0.0,
             "t_wall": 1.0, "data": {
                 "frame_id": "rgbd_camera", "width": 64, "height": 48,
                 "rgb_jpeg_b64": base64.b64encode(jpeg.tobytes()).decode(),
                 "depth_u16_b64": base64.b64encode(depth.tobytes()).decode(),
                 "fx": 60.0, "fy": 60.0, "cx": 32.0, "cy": 24.0}}
    path = tmp_path / "cam.mcap"
    with RecordingWriter(path) as writer:
        writer.write(event)
    frame = next(Recording(path).frames())
    assert np.abs(frame.rgb().astype(int) - source.astype(int)).mean() < 2.0   # JPEG q95 loss
    assert np.array_equal(frame.depth_mm(), depth)


def test_check_passes_a_closed_recording_and_decodes_every_frame(recording, trial_events):
    report = check(recording[0], use_rerun=False)
    assert report.ok, report.problems
    assert report.frames_decoded == sum(e["type"] == "camera" for e in trial_events)


def test_check_flags_a_flipped_byte_by_crc(recording, tmp_path):
    path, sizes = recording
    data = bytearray(path.read_bytes())
    data[sizes[60] - 60] ^= 0x55
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    report = check(bad, use_rerun=False)
    assert any("CRC" in p or "damaged" in p for p in report.problems), report.problems


needs_rerun = pytest.mark.skipif(rerun_cli() is None, reason="rerun CLI (rerun-sdk) not installed")


@needs_rerun
def test_rerun_mcap_check_accepts_closed_and_recovered_files(recording, tmp_path,
                                                              subprocess_env):
    path, sizes = recording
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: sizes[80]])
    fixed = tmp_path / "fixed.mcap"
    recover(cut, fixed)
    for candidate in (path, fixed):
        proc = subprocess.run([rerun_cli(), "mcap", "check", str(candidate)],
                              capture_output=True, text=True, env=subprocess_env, timeout=60)
        assert proc.returncode == 0, proc.stdout + proc.stderr


@needs_rerun
def test_rerun_export_writes_an_rrd_that_rerun_verifies_with_all_entities(recording, tmp_path,
                                                                          subprocess_env):
    rrd = tmp_path / "trial.rrd"
    export_rerun(recording[0], rrd)
    verify = subprocess.run([rerun_cli(), "rrd", "verify", str(rrd)], capture_output=True,
                            text=True, env=subprocess_env, timeout=60)
    assert verify.returncode == 0, verify.stdout + verify.stderr
    stats = subprocess.run([rerun_cli(), "rrd", "stats", str(rrd)], capture_output=True,
                           text=True, env=subprocess_env, timeout=60).stdout
    for entity in ("/camera/rgb", "/camera/depth", "/sensors/ph", "/sensors/balance_g",
                   "/events", "/world/arm/tool", "/world/labware/beaker_1", "/viewport"):
        assert f"{entity}:" in stats, entity


@needs_rerun
def test_rerun_converts_our_mcap_natively(recording, tmp_path, subprocess_env):
    rrd = tmp_path / "native.rrd"
    proc = subprocess.run([rerun_cli(), "mcap", "convert", str(recording[0]), "-o", str(rrd)],
                          capture_output=True, text=True, env=subprocess_env, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    verify = subprocess.run([rerun_cli(), "rrd", "verify", str(rrd)], capture_output=True,
                            text=True, env=subprocess_env, timeout=60)
    assert verify.returncode == 0, verify.stdout + verify.stderr


@pytest.fixture(scope="module")
def mcap_js() -> Path:
    """The @mcap/core reader script, installed into tests/recordings/js/node_modules."""
    if shutil.which("node") is None:
        pytest.skip("node is not installed; the TypeScript @mcap/core cross-check needs node>=18")
    if not (JS_DIR / "node_modules" / "@mcap" / "core").exists():
        if shutil.which("npm") is None:
            pytest.skip("npm missing; run `sh tests/recordings/js/install.sh` to enable this check")
        proc = subprocess.run(["sh", str(JS_DIR / "install.sh")], capture_output=True,
                              text=True, timeout=180)
        if proc.returncode != 0:
            pytest.skip("`sh tests/recordings/js/install.sh` failed (offline?): "
                        + proc.stderr.strip()[-300:])
    return JS_DIR / "read_mcap.mjs"


def _read_js(script: Path, path: Path, mode: str) -> dict:
    proc = subprocess.run(["node", str(script), str(path), mode], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_mcap_core_indexed_reader_sees_every_event_and_foxglove_schema(mcap_js, recording,
                                                                        trial_events):
    got = _read_js(mcap_js, recording[0], "indexed")
    assert got["seqs"] == [e["seq"] for e in trial_events]
    assert got["topics"]["/camera/rgb"]["schema"] == "foxglove.CompressedImage"
    assert got["topics"]["/camera/depth"]["schema"] == "foxglove.RawImage"
    assert {r[2] for r in got["rgb"]} == {"jpeg"}
    assert set(got["attachments"]) == {"scene.xml", "run_config.json"}
    assert got["metadata"]["labevolver.recording"]["trial_id"] == "ph-s1-test"
    assert got["statistics_message_count"] == sum(t["count"] for t in got["topics"].values())


def test_mcap_core_stream_reader_agrees_with_ours_on_a_truncated_file(mcap_js, recording,
                                                                       tmp_path):
    path, sizes = recording
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: sizes[120] + 17])
    got = _read_js(mcap_js, cut, "stream")
    assert got["seqs"] == [e["seq"] for e in read_events(cut)]
    assert len(got["seqs"]) >= 121
