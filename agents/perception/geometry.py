"""Depth geometry of the Observer: trustworthy pixels, back-projection, cylinder fits.

Pure functions of a depth image and the camera's calibration (numpy and OpenCV only), used by
``agents.perception.detect`` to segment and measure labware.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

# Points below this height belong to the bench, racks, holders and the balance housing, m.
MIN_HEIGHT_M = 0.052
# Above this the points belong to the arm (its transit height is 0.30 m; labware tops < 0.2 m).
MAX_HEIGHT_M = 0.24
# The circle fit needs a few hundred side points; more are thinned evenly.
FIT_POINTS = 400


def flying_pixel_mask(depth_m: np.ndarray, rel: float = 0.012) -> np.ndarray:
    """True where depth is trustworthy: valid and not on a depth discontinuity.

    A pixel whose 3x3 neighbourhood spans more than ``rel`` of its range straddles an edge
    (both sides of it are dropped): its depth may mix the object with the wall behind it, and
    its back-projection would float between the two and inflate the object's height. The
    dropped band also cuts the image into regions at every depth jump, which segmentation uses.
    """
    d = np.ascontiguousarray(depth_m, dtype=np.float32)
    valid = (d > 0.05) & (d < 5.0)
    kernel = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(np.where(valid, d, 0.0).astype(np.float32), kernel)
    lo = cv2.erode(np.where(valid, d, 10.0).astype(np.float32), kernel)
    return valid & ((hi - lo) <= rel * np.maximum(d, 0.1))


_RAYS: dict[tuple, np.ndarray] = {}


def _rays(h: int, w: int, fx: float, fy: float, cx: float, cy: float, rot: np.ndarray, stride: int) -> np.ndarray:
    """Per-pixel ray directions in the base frame (depth 1 along the optical axis), cached:
    the bench camera does not move, so this is computed once per calibration."""
    key = (h, w, round(fx, 6), round(fy, 6), round(cx, 6), round(cy, 6), stride, rot.round(9).tobytes())
    rays = _RAYS.get(key)
    if rays is None:
        rows, cols = np.mgrid[0:h:stride, 0:w:stride]
        cam = np.stack([(cols - cx) / fx, -(rows - cy) / fy, -np.ones_like(cols, dtype=float)], axis=-1)
        rays = (cam @ rot.T).astype(np.float64)
        if len(_RAYS) > 8:
            _RAYS.clear()
        _RAYS[key] = rays
    return rays


def back_project(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, camera_to_base: np.ndarray, stride: int = 1, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pixels -> 3-D points in the base frame (MuJoCo/OpenGL camera: looks along -z, y up).

    Returns the points (N, 3) and the (row, col) of each, subsampled by ``stride``.
    """
    h, w = depth_m.shape
    d = depth_m[::stride, ::stride]
    valid = (d > 0.05) & (d < 5.0)
    if mask is not None:
        valid &= mask[::stride, ::stride]
    rows, cols = np.nonzero(valid)
    rays = _rays(h, w, fx, fy, cx, cy, camera_to_base[:3, :3], stride)[rows, cols]
    pts = rays * d[rows, cols].astype(np.float64)[:, None] + camera_to_base[:3, 3]
    return pts, np.stack([rows * stride, cols * stride], axis=1)


def bench_points(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float, camera_to_base: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``back_project`` of the trustworthy pixels, kept where an object on the bench can be.

    The same points as back-projecting every pixel and filtering, computed in two passes: the
    height of every pixel first (one channel), the full point only for the few percent of pixels
    at labware height (most of a frame is table and wall).
    """
    h, w = depth_m.shape
    rays = _rays(h, w, fx, fy, cx, cy, camera_to_base[:3, :3], 1)
    d = depth_m.astype(np.float64)
    z = rays[..., 2] * d + camera_to_base[2, 3]
    cand = (depth_m > 0.05) & (depth_m < 5.0) & mask & (z > MIN_HEIGHT_M) & (z < MAX_HEIGHT_M)
    flat = np.flatnonzero(cand)
    pts = rays.reshape(-1, 3)[flat] * d.reshape(-1)[flat][:, None] + camera_to_base[:3, 3]
    keep = (np.abs(pts[:, 0]) < 0.7) & (pts[:, 1] > -0.45) & (pts[:, 1] < 0.5)
    flat = flat[keep]
    return pts[keep], np.stack([flat // w, flat % w], axis=1)


def view_axes(camera_to_base: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors in the bench plane: along the line of sight to ``xy`` and across it."""
    along = np.asarray(xy, dtype=float) - camera_to_base[:2, 3]
    n = float(np.linalg.norm(along))
    along = along / n if n > 1e-9 else np.array([0.0, 1.0])
    return along, np.array([along[1], -along[0]])


def fit_circle(points: np.ndarray, top_m: float, radius_m: float, along: np.ndarray) -> tuple[np.ndarray, float]:
    """Known-radius circle fit to the side surface (Gauss-Newton on sum (|p - c| - r)^2).

    Started one radius behind the side's median depth. Unbiased where the centre of the
    visible top face is not: the face's far rim borders the background and loses its pixels to
    the flying-pixel filter, pulling a face centroid ~3 mm toward the camera. The face centroid
    is the fallback for a side too hidden to fit.
    """
    side = points[points[:, 2] < top_m - 0.005]
    if len(side) < 8:
        return face_centre(points, top_m, radius_m, along), 0.0
    if len(side) > FIT_POINTS:
        side = side[:: len(side) // FIT_POINTS + 1]  # evenly thinned: the fit needs a few hundred
    s = side[:, :2]
    centre = np.median(s, axis=0) + along * radius_m
    # Coordinates as two contiguous vectors: each Gauss-Newton step is a handful of vector
    # operations and four dot products (this loop runs ~50 times per camera refresh).
    x, y = np.ascontiguousarray(s[:, 0]), np.ascontiguousarray(s[:, 1])
    cx, cy = float(centre[0]), float(centre[1])
    for _ in range(10):
        dx, dy = x - cx, y - cy
        dist = np.sqrt(dx * dx + dy * dy)
        ok = dist > 1e-6
        if not ok.all():
            if ok.sum() < 3:
                break
            dx, dy, dist = dx[ok], dy[ok], dist[ok]
        a, b, r = -dx / dist, -dy / dist, radius_m - dist
        step = least_squares_2(a, b, r)
        cx += min(max(step[0], -0.01), 0.01)
        cy += min(max(step[1], -0.01), 0.01)
        if math.sqrt(step[0] * step[0] + step[1] * step[1]) < 1e-5:
            break
    centre = np.array([cx, cy])
    res = np.linalg.norm(s - centre, axis=1) - radius_m
    # Only the near half of a cylinder is visible: points behind the axis mean it is no cylinder.
    behind = np.clip((s - centre) @ along, 0.0, None)
    return centre, float(np.sqrt(np.mean(res**2) + np.mean(behind**2)))


def least_squares_2(a: np.ndarray, b: np.ndarray, rhs: np.ndarray) -> tuple[float, float]:
    """Least-squares step of a two-parameter fit with Jacobian columns ``a``, ``b``, from its
    2x2 normal equations (what ``np.linalg.lstsq`` returns, at a tenth of its cost)."""
    saa, sab, sbb = float(a @ a), float(a @ b), float(b @ b)
    ra, rb = float(a @ rhs), float(b @ rhs)
    det = saa * sbb - sab * sab
    if abs(det) < 1e-12 * max(saa * sbb, 1e-30):
        step, *_ = np.linalg.lstsq(np.stack([a, b], axis=1), rhs, rcond=None)  # degenerate: points on a line
        return float(step[0]), float(step[1])
    return (sbb * ra - sab * rb) / det, (saa * rb - sab * ra) / det


def face_centre(points: np.ndarray, top_m: float, radius_m: float, along: np.ndarray) -> np.ndarray:
    """Axis from the visible part of the top face alone (the side is hidden).

    The face's rims border depth jumps and lose pixels, so its centroid is biased. The axis
    lies within one radius of every face point: along and across the line of sight, take the
    middle of the interval that this leaves ([far - r, near + r]).
    """
    face = points[points[:, 2] > top_m - 0.004]
    if len(face) == 0:
        face = points
    across = np.array([along[1], -along[0]])
    a, c = face[:, :2] @ along, face[:, :2] @ across
    mid_a = 0.5 * ((a.max() - radius_m) + (a.min() + radius_m))
    mid_c = 0.5 * ((c.max() - radius_m) + (c.min() + radius_m))
    return mid_a * along + mid_c * across


def occluded(depth_m: np.ndarray, pixels: np.ndarray, cluster_depth: np.ndarray) -> bool:
    """Whether something nearer to the camera borders the cluster in the image.

    Looks at a 4-px ring around the cluster's pixels: if a good share of it is at least 2 cm
    nearer than the cluster, part of the object may be hidden behind it, and its visible top
    and width are lower bounds only.
    """
    r0, c0 = pixels.min(axis=0) - 5
    r1, c1 = pixels.max(axis=0) + 6
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1), depth_m.shape[0]), min(int(c1), depth_m.shape[1])
    mask = np.zeros((r1 - r0, c1 - c0), np.uint8)
    mask[pixels[:, 0] - r0, pixels[:, 1] - c0] = 1
    ring = (cv2.dilate(mask, np.ones((9, 9), np.uint8)) > 0) & (mask == 0)
    d = depth_m[r0:r1, c0:c1][ring]
    d = d[d > 0.05]
    if len(d) == 0:
        return False
    return bool((d < float(np.median(cluster_depth)) - 0.02).mean() > 0.12)
