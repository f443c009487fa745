"""Fiducial tags on labware (ArUco 4x4), as an optional identity source for the Observer.

Off by default (``Observer(fiducials=True)`` or ``detect(..., fiducials=True)``): colour and
shape identify the default bench reliably (docs/agents.md has the figures), and a 4x4 tag needs
about 5 px per cell to decode, i.e. ~30 mm of tag at the bench camera's 0.9 m and 640x480: it
fits the beaker's side, not a 16 mm tube. Where a tag is decoded it names the cluster it lies on
outright, whatever the colours look like; clusters without a tag fall back to appearance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np


class Region(Protocol):
    """What a tag is matched against: an image region and its points (``detect.Cluster`` is one)."""

    pixels: np.ndarray  # (N, 2) row, col
    points: np.ndarray  # (N, 3) base frame

ARUCO_DICTIONARY = cv2.aruco.DICT_4X4_50

# Tag id -> object id on the default bench (what a technician sticks where).
DEFAULT_TAG_MAP: dict[int, str] = {
    0: "beaker",
    1: "probe",
    2: "rod",
    3: "tube_water",
    4: "tube_acid",
    5: "tube_base",
    6: "tube_salt",
    7: "rinse_cup",
    8: "source_beaker",
}

TAG_CONFIDENCE = 0.99


@dataclass(frozen=True)
class Tag:
    id: int
    corners: np.ndarray  # (4, 2) pixel (col, row), clockwise from top-left
    centre: np.ndarray  # (2,) pixel (col, row)


def _detector() -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    # Small tags on glass: refine corners, accept markers down to ~12 px across.
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.minMarkerPerimeterRate = 0.02
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY), params)


def decode_tags(rgb: np.ndarray) -> list[Tag]:
    """Every ArUco tag of the dictionary that OpenCV decodes in ``rgb`` (H, W, 3 uint8)."""
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    corners, ids, _rejected = _detector().detectMarkers(grey)
    if ids is None:
        return []
    out = []
    for c, i in zip(corners, ids.ravel()):
        pts = c.reshape(4, 2).astype(float)
        out.append(Tag(int(i), pts, pts.mean(axis=0)))
    return out


def tags_on_clusters(rgb: np.ndarray, found: list[Region], tag_map: dict[int, str], allowed: set[str], max_px: float = 6.0) -> dict[int, tuple[str, float]]:
    """Cluster index -> (object id, confidence) for each decoded tag that lies on a cluster.

    A tag lies on the cluster that has a pixel within ``max_px`` of the tag's centre (a tag
    on glass is flat and shows as a surface of the object). A tag whose id is not in
    ``tag_map`` or names an object not asked for is ignored; two tags on one cluster keep the
    first; the same object tagged on two clusters keeps the larger cluster.
    """
    out: dict[int, tuple[str, float]] = {}
    claimed: dict[str, int] = {}
    for tag in decode_tags(rgb):
        obj_id = tag_map.get(tag.id)
        if obj_id is None or obj_id not in allowed:
            continue
        best, best_d = None, max_px
        for i, c in enumerate(found):
            d = float(np.min(np.hypot(c.pixels[:, 1] - tag.centre[0], c.pixels[:, 0] - tag.centre[1])))
            if d <= best_d:
                best, best_d = i, d
        if best is None or best in out:
            continue
        if obj_id in claimed:
            other = claimed[obj_id]
            if len(found[other].points) >= len(found[best].points):
                continue
            del out[other]
        out[best] = (obj_id, TAG_CONFIDENCE)
        claimed[obj_id] = best
    return out


def marker_image(tag_id: int, side_px: int) -> np.ndarray:
    """The tag as a (side_px, side_px) uint8 image with a one-cell white quiet zone, for
    printing labels (and for tests that paste tags into rendered frames)."""
    inner = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY), tag_id, side_px)
    border = max(side_px // 6, 2)
    return cv2.copyMakeBorder(inner, border, border, border, border, cv2.BORDER_CONSTANT, value=255)
