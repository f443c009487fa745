"""A synthetic, trial-shaped event stream, and a recorder process for the crash benchmark.

Until the real trial loop records itself, this stands in for it: a pH-titration-like trial with
the event mix of docs/contracts.md, sensor readings at 10 Hz and RGB-D frames at 5 Hz of lab time.
Deterministic for a given seed.

Run as ``python -m recordings.synthetic OUT.mcap [--steps N] [--seed S]``: it records the stream
and prints ``ack <seq>`` on stdout (flushed) after each :meth:`RecordingWriter.write` returns, so
a parent that kills it knows exactly which events were acknowledged.
"""

from __future__ import annotations

import argparse
import base64
import sys
import time
from typing import Any, Iterator

import numpy as np

SENSOR_HZ = 10.0
CAMERA_HZ = 5.0
DISPATCH_LAB_S = 10.0   # lab seconds one dispatched skill takes (a pour is ~10 s)


def synthetic_frames(width: int = 320, height: int = 240, count: int = 6, seed: int = 0,
                     ) -> list[dict[str, Any]]:
    """``count`` distinct camera payloads (JPEG RGB + uint16 depth), as in docs/contracts.md."""
    import cv2

    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width]
    payloads = []
    for i in range(count):
        rgb = np.zeros((height, width, 3), np.uint8)
        rgb[..., 0] = (xx * 255 // width + 40 * i) % 256
        rgb[..., 1] = yy * 255 // height
        rgb[..., 2] = 128
        cx, cy = width // 2 + 10 * i, height // 2
        rgb[(xx - cx) ** 2 + (yy - cy) ** 2 < (height // 6) ** 2] = (200, 220, 255)   # beaker
        rgb = np.clip(rgb + rng.normal(0, 4, rgb.shape), 0, 255).astype(np.uint8)
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                                [cv2.IMWRITE_JPEG_QUALITY, 90])
        assert ok
        depth = (800 + 50 * np.sin(xx / 17.0 + i) + yy).astype("<u2")
        payloads.append({
            "frame_id": "rgbd_camera", "width": width, "height": height,
            "rgb_jpeg_b64": base64.b64encode(jpeg.tobytes()).decode(),
            "depth_u16_b64": base64.b64encode(depth.tobytes()).decode(),
            "fx": 0.9 * width, "fy": 0.9 * width, "cx": width / 2, "cy": height / 2,
        })
    return payloads


def synthetic_trial(steps: int = 12, seed: int = 0, trial_id: str = "synthetic-ph-0",
                    frames: list[dict[str, Any]] | None = None, t_wall0: float | None = None,
                    ) -> Iterator[dict[str, Any]]:
    """Yield a trial's events: start, retrieval, per step state/proposal/gate/decision/dispatch
    with sensors and camera frames during the dispatch, checkpoints, memory updates, end."""
    rng = np.random.default_rng(seed)
    frames = frames if frames is not None else synthetic_frames(seed=seed)
    t_wall0 = time.time() if t_wall0 is None else t_wall0
    seq = 0
    t_lab = 0.0
    ph, mass = 7.74, 50.0
    step = 0

    def ev(kind: str, data: dict[str, Any]) -> dict[str, Any]:
        nonlocal seq
        event = {"type": kind, "trial_id": trial_id, "seq": seq, "step": step,
                 "t_lab": round(t_lab, 4), "t_wall": t_wall0 + t_lab / 50.0, "data": data}
        seq += 1
        return event

    yield ev("trial.start", {"goal": "pH 5.0 +- 0.2", "task": "ph", "method": "labevolver",
                             "policy": "scripted", "seed": seed, "lab_profile_id": "lab-synthetic"})
    yield ev("log", {"level": "info", "message": f"trial {trial_id} started", "name": "trial"})
    yield ev("retrieval", {"query": {"goal": "pH 5.0", "ph0": ph}, "ids": ["exp-1", "exp-7"],
                           "scores": [0.82, 0.41], "texts": ["add ~8 g acid first", "re-measure"]})
    for step in range(1, steps + 1):
        yield ev("state", {
            "A": {"gripper": "open", "holding": None,
                  "tool_pose": [0.3, 0.1 * np.sin(step), 0.4, 1.0, 0.0, 0.0, 0.0]},
            "E": {"beaker_1": {"pose": [0.5, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0], "mass_g": mass,
                               "ph": ph},
                  "acid_tube": {"pose": [0.45, 0.2, 0.05, 1.0, 0.0, 0.0, 0.0]}},
            "O": {"ph": ph, "balance_g": mass}})
        action = {"k": "pour", "theta": {"source": "acid_tube", "target": "beaker_1",
                                         "amount_g": round(float(rng.uniform(0.5, 4)), 2)}}
        yield ev("proposal", {"intent": "lower pH", "action": action, "raw": "pour acid"})
        blocked = rng.random() < 0.1
        yield ev("gate", {"verdict": "block" if blocked else "pass", "layer": "phys" if blocked
                          else None, "code": "overflow" if blocked else None})
        if blocked:
            continue
        yield ev("decision", {"decision": "approve", "by": "rule:auto", "action_hash": f"{step:08x}"})
        start = t_lab
        next_cam = start
        n_ticks = int(DISPATCH_LAB_S * SENSOR_HZ)
        for tick in range(n_ticks):
            t_lab = start + tick / SENSOR_HZ
            mass += action["theta"]["amount_g"] / n_ticks
            ph -= 0.02 * rng.random()
            yield ev("sensor", {"balance_g": round(mass, 3), "balance_stable": tick > n_ticks - 5,
                                "ph": round(ph, 3), "ec_us_cm": round(300 + 10 * (7 - ph), 1)})
            if t_lab >= next_cam:
                yield ev("camera", dict(frames[(seq // 7) % len(frames)]))
                next_cam += 1.0 / CAMERA_HZ
        t_lab = start + DISPATCH_LAB_S
        yield ev("dispatch", {"action": action, "result": "ok", "feedback": {"ph": ph},
                              "lab_s": DISPATCH_LAB_S})
        if step % 5 == 0:
            yield ev("checkpoint", {"summary": f"{step} pours, pH {ph:.2f}", "progress": step / steps})
            yield ev("log", {"level": "info", "message": f"checkpoint at step {step}",
                             "name": "supervisor"})
    yield ev("memory", {"op": "ADD", "experience_id": "exp-12", "delta": 1.0})
    yield ev("trial.end", {"success": abs(ph - 5.0) < 0.2, "metrics": {"lab_s": t_lab}})


def _main(argv: list[str] | None = None) -> int:
    from .writer import RecordingWriter

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--durability", choices=["process", "power"], default="process")
    args = parser.parse_args(argv)
    meta = {"trial_id": f"synthetic-{args.seed}", "lab_profile_id": "lab-synthetic"}
    attachments = {"scene.xml": ("application/xml", b"<mujoco model='synthetic'/>")}
    out = sys.stdout
    with RecordingWriter(args.out, meta, attachments, durability=args.durability) as writer:
        for event in synthetic_trial(args.steps, args.seed, meta["trial_id"]):
            writer.write(event)
            out.write(f"ack {event['seq']}\n")
            out.flush()
    out.write("done\n")
    out.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
