"""Render the bench as the RGB-D camera sees it, for the docs: ``python -m sim.snapshot DIR``.

Writes ``bench_rgb.png`` (the colour frame), ``bench_depth.png`` (depth, colour-mapped, near =
warm) and ``bench_overview.png`` (a wider view with shadows, showing the whole arm) while the arm
holds the acid tube over the balance.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def depth_colormap(depth_m: np.ndarray, near_m: float = 0.5, far_m: float = 1.3) -> np.ndarray:
    """Depth (m) as an RGB image: turbo colour map from ``near_m`` (red) to ``far_m`` (blue)."""
    import cv2

    d = np.clip((depth_m - near_m) / (far_m - near_m), 0.0, 1.0)
    img = cv2.applyColorMap((255 * (1.0 - d)).astype(np.uint8), cv2.COLORMAP_TURBO)
    return img[:, :, ::-1]


def render(out_dir: Path) -> list[Path]:
    import cv2
    import mujoco

    from sim import Lab, LabCfg
    from sim import scene as sc

    lab = Lab(LabCfg(camera=True), seed=0)
    grasp = lab.data.site("tube_acid_grasp").xpos.tolist()
    for act in (
        {"action": "grasp", "args": {"object": "tube_acid", "at": grasp}},
        {"action": "dispense", "args": {"reagent": "HCl", "mass_g": 6.0}},
        {"action": "move_to", "args": {"target": "beaker"}},
    ):
        r = lab.execute(act)
        if not r.ok:
            raise RuntimeError(f"{act['action']}: {r.fault}: {r.message}")
    frame = lab.capture_rgbd()
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "bench_rgb.png", out_dir / "bench_depth.png", out_dir / "bench_overview.png"]
    cv2.imwrite(str(paths[0]), frame.rgb[:, :, ::-1])
    cv2.imwrite(str(paths[1]), depth_colormap(frame.depth_m)[:, :, ::-1])

    # Overview: a free camera from the front left, higher, with shadows on.
    for i in range(lab.model.nlight):
        lab.model.light_castshadow[i] = lab.model.light(i).name == "ceiling"
    renderer = mujoco.Renderer(lab.model, sc.CAMERA_HEIGHT, sc.CAMERA_WIDTH)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [0.0, 0.2, 0.25]
    cam.distance, cam.azimuth, cam.elevation = 1.7, 62.0, -24.0
    renderer.update_scene(lab.data, cam)
    cv2.imwrite(str(paths[2]), renderer.render()[:, :, ::-1])
    renderer.close()
    lab.close()
    return paths


if __name__ == "__main__":
    for p in render(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/images")):
        print(p)
