"""The latest camera frame drawn in the terminal with half-block characters.

Each terminal cell shows two pixels: the upper one as the foreground of "▀", the lower one
as its background. The JPEG of a ``camera`` event is decoded with OpenCV, off the UI thread
in a live run (it costs a few ms), and shrunk to a small thumbnail the widget scales to fit.
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style

#: Thumbnail kept per frame (pixels); the widget scales it to its own size.
THUMB_W, THUMB_H = 160, 120


def decode_thumbnail(camera_data: dict[str, Any], width: int = THUMB_W, height: int = THUMB_H) -> np.ndarray | None:
    """RGB ``(height, width, 3)`` uint8 from a camera event's ``rgb_jpeg_b64``; None if absent."""
    import cv2  # lazy: only the camera view needs it

    b64 = camera_data.get("rgb_jpeg_b64")
    if not b64:
        return None
    buf = np.frombuffer(base64.b64decode(b64), np.uint8)
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if bgr is None:
        return None
    small = cv2.resize(bgr, (width, height), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(small, cv2.COLOR_BGR2RGB)


def fit(rgb: np.ndarray, cells_w: int, cells_h: int) -> np.ndarray:
    """Scale to at most ``cells_w`` x ``2*cells_h`` pixels, keeping the aspect ratio."""
    import cv2

    h, w = rgb.shape[:2]
    scale = min(cells_w / w, (2 * cells_h) / h)
    new_w, new_h = max(1, int(w * scale)), max(2, int(h * scale) // 2 * 2)
    return cv2.resize(rgb, (new_w, new_h), interpolation=cv2.INTER_AREA)


def half_block_lines(rgb: np.ndarray) -> list[list[Segment]]:
    """One list of segments per terminal row (two pixel rows)."""
    h = rgb.shape[0] - rgb.shape[0] % 2
    lines = []
    for y in range(0, h, 2):
        top, bottom = rgb[y], rgb[y + 1]
        row = []
        for (r1, g1, b1), (r2, g2, b2) in zip(top.tolist(), bottom.tolist()):
            row.append(Segment("▀", Style(color=Color.from_rgb(r1, g1, b1), bgcolor=Color.from_rgb(r2, g2, b2))))
        lines.append(row)
    return lines
