"""The latest camera frame drawn in the terminal with half-block characters.

Each terminal cell shows two pixels: the upper one as the foreground of "▀", the lower one
as its background. The JPEG of a ``camera`` event is decoded with OpenCV, off the UI thread
in a live run (it costs a few ms), and shrunk to a small thumbnail the widget scales to fit.
"""

from __future__ import annotations

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style

# Decoding lives with the trial runtime (it runs off the UI thread); re-exported for the views.
from labconsole.runtime.thumbnail import THUMB_H, THUMB_W, decode_thumbnail  # noqa: F401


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
