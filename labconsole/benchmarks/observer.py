"""Observer accuracy on rendered scenes: pose error and identification rate per condition.

Each scene is the default bench with its graspable labware displaced at random (seeded), so the
Observer cannot win by knowing where things usually stand. On top of that a condition is applied:

- ``nominal``: the rendered frame as it is;
- ``noise``: D435-like depth noise (sigma growing with range squared), 1 mm quantisation,
  2 % depth dropout, and Gaussian RGB noise;
- ``dim`` / ``bright``: the bench lights at 45 % / 160 % of their power;
- ``warm``: a warm (tungsten-like) colour cast on every light;
- ``occlusion``: two objects per scene are partly covered (about 40 % of their image box) by
  a grey occluder 2-5 cm in front of it (a hand, a bottle, a cable).

Truth is the simulator's grasp site of each object; the Observer sees only the frame. A detection
counts as a correct identification if it names the object and lies within 15 mm of its grasp
point (the arm's grasp tolerance). The figures go into docs/agents.md.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from sim import Lab

NAME = "observer"
HELP = "Observer pose error (mm, p50/p95) and identification rate on rendered scenes, per condition"

CONDITIONS = ("nominal", "noise", "dim", "bright", "warm", "occlusion")
GRASP_TOLERANCE_M = 0.015


@dataclass
class Scene:
    """One rendered frame and the truth it was rendered from."""

    frame: Any
    truth: dict[str, np.ndarray]  # object id -> grasp point, base frame, m
    occluded: list[str]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenes", type=int, default=8, help="scenes per condition (default 8)")
    parser.add_argument("--conditions", default=",".join(CONDITIONS), help=f"comma-separated subset of {', '.join(CONDITIONS)}")
    parser.add_argument("--seed", type=int, default=0, help="seed of the displacements and noise")
    parser.add_argument("--displace-mm", type=float, default=20.0, help="max displacement of each object from its home, mm (default 20)")
    parser.add_argument("--fiducials", action="store_true", help="also use fiducial tags (needs a scene with tag textures)")


def graspables(lab: Lab) -> list[str]:
    return [name for name in lab.scene.graspables()]


def _free_qpos(lab: Lab, body: str) -> int:
    m = lab.model
    return int(m.jnt_qposadr[m.body(body).jntadr[0]])


def displace(lab: Lab, rng: np.random.Generator, max_m: float) -> None:
    """Move each graspable object by up to ``max_m`` in x and y (no physics step: a pose, not a
    push). Tubes move less: their rack holes allow only a few mm."""
    import mujoco

    for name in graspables(lab):
        adr = _free_qpos(lab, name)
        lim = max_m * (0.25 if name.startswith("tube_") else 1.0)
        lab.data.qpos[adr : adr + 2] += rng.uniform(-lim, lim, size=2)
    mujoco.mj_forward(lab.model, lab.data)


def truth_points(lab: Lab) -> dict[str, np.ndarray]:
    return {name: lab.data.site(f"{name}_grasp").xpos.copy() for name in graspables(lab)}


class _Lighting:
    """Scale or tint the bench lights for one render, then put them back."""

    def __init__(self, lab: Lab, gain: tuple[float, float, float]):
        self.lab, self.gain = lab, np.asarray(gain)

    def __enter__(self) -> None:
        m = self.lab.model
        self.saved = (m.light_diffuse.copy(), m.light_ambient.copy(), m.vis.headlight.diffuse.copy(), m.vis.headlight.ambient.copy())
        m.light_diffuse[:] = m.light_diffuse * self.gain
        m.light_ambient[:] = m.light_ambient * self.gain
        m.vis.headlight.diffuse[:] = m.vis.headlight.diffuse * self.gain
        m.vis.headlight.ambient[:] = m.vis.headlight.ambient * self.gain

    def __exit__(self, *exc: Any) -> None:
        m = self.lab.model
        m.light_diffuse[:], m.light_ambient[:], m.vis.headlight.diffuse[:], m.vis.headlight.ambient[:] = self.saved


_GAINS = {"dim": (0.45, 0.45, 0.45), "bright": (1.6, 1.6, 1.6), "warm": (1.15, 0.95, 0.7)}


def project(frame: Any, points: np.ndarray) -> np.ndarray:
    """Base-frame points (N, 3) -> pixel (col, row) of the camera (OpenGL convention)."""
    t = frame.camera_to_base
    cam = (np.asarray(points) - t[:3, 3]) @ t[:3, :3]
    z = -cam[:, 2]
    return np.stack([frame.cx + frame.fx * cam[:, 0] / z, frame.cy - frame.fy * cam[:, 1] / z], axis=1)


def add_depth_noise(frame: Any, rng: np.random.Generator) -> Any:
    d = frame.depth_m.astype(np.float64)
    sigma = 0.0026 * d**2  # stereo: sigma_z = z^2 * subpixel / (f * baseline)
    d = d + rng.normal(0.0, 1.0, d.shape) * sigma
    d = np.round(d * 1000.0) / 1000.0  # uint16 millimetres on the wire
    d[rng.random(d.shape) < 0.02] = 0.0  # dropout: no stereo match
    rgb = np.clip(frame.rgb.astype(np.float64) + rng.normal(0.0, 6.0, frame.rgb.shape), 0, 255).astype(np.uint8)
    return replace(frame, rgb=rgb, depth_m=d.astype(np.float32))


def add_occluders(frame: Any, lab: Lab, truth: dict[str, np.ndarray], rng: np.random.Generator, n: int = 2) -> tuple[Any, list[str]]:
    """Cover about 40 % of the image box of ``n`` objects with a nearer grey patch."""
    rgb, depth = frame.rgb.copy(), frame.depth_m.copy()
    names = list(rng.choice(sorted(truth), size=min(n, len(truth)), replace=False))
    for name in names:
        grasp = truth[name]
        body = lab.data.xpos[lab.model.body(name).id]
        bottom = 2 * body[2] - grasp[2] - 0.02  # symmetric about the body centre
        radius = 0.035 if "beaker" in name else 0.01
        corners = np.array([[grasp[0] + sx * radius, grasp[1], z] for sx in (-1, 1) for z in (grasp[2] + 0.01, bottom)])
        px = project(frame, corners)
        c0, r0 = np.floor(px.min(axis=0)).astype(int)
        c1, r1 = np.ceil(px.max(axis=0)).astype(int)
        w, h = c1 - c0, r1 - r0
        side = rng.integers(4)  # cover from the left, right, top or bottom
        if side == 0:
            box = (c0 - 2, r0 - 2, c0 + int(0.4 * w), r1 + 2)
        elif side == 1:
            box = (c1 - int(0.4 * w), r0 - 2, c1 + 2, r1 + 2)
        elif side == 2:
            box = (c0 - 2, r0 - 2, c1 + 2, r0 + int(0.4 * h))
        else:
            box = (c0 - 2, r1 - int(0.4 * h), c1 + 2, r1 + 2)
        x0, y0, x1, y1 = (max(0, box[0]), max(0, box[1]), min(rgb.shape[1], box[2]), min(rgb.shape[0], box[3]))
        if x1 <= x0 or y1 <= y0:
            continue
        # In front of the object (its range along the optical axis), not of what is behind it.
        obj_range = float(-((grasp - frame.camera_to_base[:3, 3]) @ frame.camera_to_base[:3, :3])[2])
        occ_range = obj_range - radius - rng.uniform(0.02, 0.05)
        # z-buffered: what is already nearer than the occluder stays in front of it.
        patch = depth[y0:y1, x0:x1]
        hide = (patch <= 0) | (patch > occ_range)
        patch[hide] = occ_range
        grey = int(rng.integers(60, 180))
        rgb[y0:y1, x0:x1][hide] = (grey, grey, int(grey * 0.9))
    return replace(frame, rgb=rgb, depth_m=depth), names


def make_scene(lab: Lab, condition: str, seed: int, displace_m: float = 0.02) -> Scene:
    """Reset the lab, displace its labware (seeded) and render ``condition``."""
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; use one of {', '.join(CONDITIONS)}")
    rng = np.random.default_rng(seed)
    lab.reset(seed=seed, scenario="ph")
    displace(lab, rng, displace_m)
    truth = truth_points(lab)
    if condition in _GAINS:
        with _Lighting(lab, _GAINS[condition]):
            frame = lab.capture_rgbd()
    else:
        frame = lab.capture_rgbd()
    occluded: list[str] = []
    if condition == "noise":
        frame = add_depth_noise(frame, rng)
    elif condition == "occlusion":
        frame, occluded = add_occluders(frame, lab, truth, rng)
    return Scene(frame, truth, occluded)


def score(detections: list[Any], truth: dict[str, np.ndarray]) -> dict[str, Any]:
    """Per object: identified (right id within tolerance), its pose error, or why not."""
    by_id = {d.id: d for d in detections}
    out: dict[str, Any] = {}
    for name, point in truth.items():
        det = by_id.get(name)
        if det is None:
            out[name] = {"status": "missed"}
            continue
        err = float(np.linalg.norm(np.asarray(det.grasp_point) - point))
        status = "identified" if err <= GRASP_TOLERANCE_M else "wrong"
        out[name] = {"status": status, "error_mm": err * 1000.0, "confidence": det.confidence}
    return out


def _pct(values: list[float], q: float) -> float | None:
    if not values:
        return None
    return float(np.percentile(values, q))


def evaluate(lab: Lab, conditions: list[str], scenes: int, seed: int = 0, displace_m: float = 0.02, fiducials: bool = False) -> dict[str, Any]:
    from agents.perception.catalogue import DEFAULT_CATALOGUE
    from agents.perception.detect import detect

    results: dict[str, Any] = {}
    for cond in conditions:
        errors: list[float] = []
        n_obj = n_ok = n_wrong = 0
        conf_ok: list[float] = []
        conf_wrong: list[float] = []
        times: list[float] = []
        for i in range(scenes):
            sc = make_scene(lab, cond, seed * 1000 + i, displace_m)
            f = sc.frame
            t0 = time.perf_counter()
            dets = detect(f.rgb, f.depth_m, f.fx, f.fy, f.cx, f.cy, f.camera_to_base, DEFAULT_CATALOGUE, fiducials=fiducials)
            times.append(time.perf_counter() - t0)
            for name, r in score(dets, sc.truth).items():
                n_obj += 1
                if r["status"] == "identified":
                    n_ok += 1
                    errors.append(r["error_mm"])
                    conf_ok.append(r["confidence"])
                elif r["status"] == "wrong":
                    n_wrong += 1
                    conf_wrong.append(r["confidence"])
        results[cond] = {
            "objects": n_obj,
            "identification_rate": round(n_ok / n_obj, 4) if n_obj else None,
            "wrong_rate": round(n_wrong / n_obj, 4) if n_obj else None,
            "pose_error_mm_p50": _round(_pct(errors, 50)),
            "pose_error_mm_p95": _round(_pct(errors, 95)),
            "confidence_identified_mean": _round(statistics.fmean(conf_ok) if conf_ok else None, 3),
            "confidence_wrong_mean": _round(statistics.fmean(conf_wrong) if conf_wrong else None, 3),
            "detect_ms_p50": _round(_pct([t * 1000 for t in times], 50)),
        }
    return results


def _round(v: float | None, nd: int = 2) -> float | None:
    return None if v is None else round(v, nd)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from sim import Lab, LabCfg

    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    lab = Lab(LabCfg())
    try:
        per = evaluate(lab, conditions, args.scenes, args.seed, args.displace_mm / 1000.0, args.fiducials)
    finally:
        lab.close()
    table = [{"condition": c, **{k: v for k, v in r.items() if k != "objects"}} for c, r in per.items()]
    objects = next(iter(per.values()))["objects"] // max(args.scenes, 1) if per else 0
    return {"scenes_per_condition": args.scenes, "objects_per_scene": objects, "displace_mm": args.displace_mm, "fiducials": args.fiducials, "table": table}
