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


_STYLES: dict[tuple[int, ...], Style] = {}


def _style(key: tuple[int, ...]) -> Style:
    style = _STYLES.get(key)
    if style is None:
        if len(_STYLES) > 50_000:
            _STYLES.clear()
        r1, g1, b1, r2, g2, b2 = key
        style = _STYLES[key] = Style(color=Color.from_rgb(r1, g1, b1), bgcolor=Color.from_rgb(r2, g2, b2))
    return style


def half_block_lines(rgb: np.ndarray) -> list[list[Segment]]:
    """One list of segments per terminal row (two pixel rows).

    Colours are quantised to 5 bits per channel (invisible at this size) so the styles of a
    frame mostly come from a cache: building a frame is then a few ms, not tens.
    """
    h = rgb.shape[0] - rgb.shape[0] % 2
    q = (rgb[:h] & 0xF8).astype(np.uint8)
    pairs = np.concatenate([q[0::2], q[1::2]], axis=2)  # (rows, width, 6): top rgb, bottom rgb
    return [[Segment("▀", _style(tuple(px))) for px in row] for row in pairs.tolist()]
