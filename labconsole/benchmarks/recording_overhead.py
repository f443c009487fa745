"""Cost of recording a trial: wall time of producing a trial-sized stream with and without writing."""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

NAME = "recording_overhead"
HELP = "wall time of a synthetic trial's event stream with vs without the MCAP recorder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=12, help="trial steps (~130 events each)")
    parser.add_argument("--repeats", type=int, default=3, help="best of N runs")
    parser.add_argument("--durability", choices=["process", "power"], default="process", help="process: each event handed to the OS (survives kill -9; default); power: also fsync-ed")
    parser.add_argument("--width", type=int, default=320, help="camera width, px")
    parser.add_argument("--height", type=int, default=240, help="camera height, px")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from recordings import RecordingWriter
    from recordings.synthetic import synthetic_frames, synthetic_trial

    frames = synthetic_frames(args.width, args.height)
    events = list(synthetic_trial(args.steps, 0, "overhead", frames))
    kinds = {"camera": [e for e in events if e["type"] == "camera"],
             "other": [e for e in events if e["type"] != "camera"]}
    workdir = Path(tempfile.mkdtemp(prefix="recording_overhead_"))

    def produce_only() -> float:
        t0 = time.perf_counter()
        for event in synthetic_trial(args.steps, 0, "overhead", frames):
            pass
        return time.perf_counter() - t0

    def produce_and_record() -> float:
        t0 = time.perf_counter()
        with RecordingWriter(workdir / "trial.mcap", {"trial_id": "overhead"},
                             durability=args.durability, if_exists="replace") as writer:
            for event in synthetic_trial(args.steps, 0, "overhead", frames):
                writer.write(event)
        return time.perf_counter() - t0

    def per_event(sample: list[dict[str, Any]]) -> float:
        with RecordingWriter(workdir / "kind.mcap", durability=args.durability, if_exists="replace") as writer:
            t0 = time.perf_counter()
            for event in sample:
                writer.write(event)
            return (time.perf_counter() - t0) / max(1, len(sample))

    bare = min(produce_only() for _ in range(args.repeats))
    recorded = min(produce_and_record() for _ in range(args.repeats))
    size = os.path.getsize(workdir / "trial.mcap")
    camera_us = 1e6 * min(per_event(kinds["camera"]) for _ in range(args.repeats))
    other_us = 1e6 * min(per_event(kinds["other"]) for _ in range(args.repeats))
    import shutil

    shutil.rmtree(workdir, ignore_errors=True)
    write_s = max(0.0, recorded - bare)
    return {
        "events": len(events),
        "camera_frames": len(kinds["camera"]),
        "durability": args.durability,
        "produce_only_s": round(bare, 4),
        "produce_and_record_s": round(recorded, 4),
        "recording_s": round(write_s, 4),
        "per_event_us": round(1e6 * write_s / len(events), 1),
        "per_camera_event_us": round(camera_us, 1),
        "per_other_event_us": round(other_us, 1),
        "file_bytes": size,
        "lab_time_s": events[-1]["t_lab"],
        "note": "overhead vs a real headless trial = recording_s / that trial's wall time",
    }
