"""Find and identify labware in an RGB-D frame.

Classic pipeline, no learned model: back-project depth into the robot base frame with the
camera's calibration, keep points above the bench, cluster them on a 1 cm grid of the bench
plane, and identify each cluster by its colour and size against the lab's labware catalogue
(colour-coded labware, as many labs use). Each detection carries a confidence from how well
colour and size matched.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# Points below this height belong to the bench, racks, holders and the balance housing, m.
_MIN_HEIGHT_M = 0.05
_GRID_M = 0.01


@dataclass(frozen=True)
class Appearance:
    """What a piece of labware looks like: mean colour (RGB 0-255) and size (m)."""

    kind: str
    rgb: tuple[int, int, int]
    height_m: float  # top above the bench
    width_m: float  # footprint diameter


@dataclass
class Detection:
    id: str
    kind: str
    top_centre: np.ndarray  # [x, y, z] of the top of the object's axis, base frame, m
    grasp_point: np.ndarray  # where the gripper closes: 1 cm below the top, on the axis
    confidence: float
    n_points: int


def back_project(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, camera_to_base: np.ndarray, stride: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Pixels -> 3-D points in the base frame (MuJoCo/OpenGL camera: looks along -z, y up).

    Returns the points (N, 3) and the (row, col) of each, subsampled by ``stride``.
    """
    h, w = depth_m.shape
    rows, cols = np.mgrid[0:h:stride, 0:w:stride]
    d = depth_m[rows, cols]
    valid = (d > 0.05) & (d < 5.0)
    rows, cols, d = rows[valid], cols[valid], d[valid]
    x = (cols - cx) * d / fx
    y = -(rows - cy) * d / fy
    z = -d
    pts_cam = np.stack([x, y, z], axis=1)
    pts = pts_cam @ camera_to_base[:3, :3].T + camera_to_base[:3, 3]
    return pts, np.stack([rows, cols], axis=1)


def detect(rgb: np.ndarray, depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, camera_to_base: np.ndarray, catalogue: dict[str, Appearance]) -> list[Detection]:
    """Detect and identify the catalogue's objects; at most one detection per object id."""
    pts, pix = back_project(depth_m, fx, fy, cx, cy, camera_to_base)
    keep = (pts[:, 2] > _MIN_HEIGHT_M) & (np.abs(pts[:, 0]) < 0.7) & (pts[:, 1] > -0.45) & (pts[:, 1] < 0.5)
    pts, pix = pts[keep], pix[keep]
    if len(pts) == 0:
        return []
    gx = np.floor((pts[:, 0] + 0.7) / _GRID_M).astype(int)
    gy = np.floor((pts[:, 1] + 0.45) / _GRID_M).astype(int)
    grid = np.zeros((gy.max() + 2, gx.max() + 2), np.uint8)
    grid[gy, gx] = 1
    n_labels, labels = cv2.connectedComponents(grid, connectivity=8)
    cluster_of = labels[gy, gx]
    colours = rgb[pix[:, 0], pix[:, 1]].astype(float)

    candidates: list[tuple[float, str, Detection]] = []
    for label in range(1, n_labels):
        sel = cluster_of == label
        if sel.sum() < 15:
            continue
        cp = pts[sel]
        top = float(np.percentile(cp[:, 2], 98))
        width = float(np.percentile(cp[:, 0], 97) - np.percentile(cp[:, 0], 3))
        mean_rgb = np.median(colours[sel], axis=0)
        for obj_id, app in catalogue.items():
            colour_err = float(np.linalg.norm(mean_rgb - np.array(app.rgb))) / 255.0
            size_err = abs(top - app.height_m) / max(app.height_m, 0.02) + abs(width - app.width_m) / max(app.width_m, 0.01)
            conf = float(np.exp(-3.0 * colour_err) * np.exp(-1.5 * size_err))
            if conf < 0.2:
                continue
            x = float(np.median(cp[:, 0]))
            # The camera sees the front of a cylinder: its axis lies one radius behind the
            # nearest surface points.
            y_front = float(np.percentile(cp[:, 1], 5))
            y = y_front + app.width_m / 2
            top_centre = np.array([x, y, top])
            det = Detection(obj_id, app.kind, top_centre, top_centre - np.array([0, 0, 0.01]), conf, int(sel.sum()))
            candidates.append((conf, obj_id, det))
    # Greedy assignment: best-matching (cluster, id) pairs first, each id and cluster once.
    candidates.sort(key=lambda c: -c[0])
    taken_ids: set[str] = set()
    taken_pos: list[np.ndarray] = []
    out: list[Detection] = []
    for conf, obj_id, det in candidates:
        if obj_id in taken_ids or any(np.linalg.norm(det.top_centre[:2] - p[:2]) < 0.02 for p in taken_pos):
            continue
        taken_ids.add(obj_id)
        taken_pos.append(det.top_centre)
        out.append(det)
    return out
