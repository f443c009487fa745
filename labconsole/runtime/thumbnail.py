"""Camera frames shrunk for the console: decoded off the UI thread, carried as plain bytes.

The JPEG of a ``camera`` event is decoded with OpenCV (a few ms) in the trial's thread (or the
lab process) and shrunk to a small thumbnail; the console's camera view scales it to fit.
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

from labconsole.runtime.protocol import CameraThumbnail

#: Thumbnail kept per frame (pixels); the widget scales it to its own size.
THUMB_W, THUMB_H = 160, 120


def decode_thumbnail(camera_data: dict[str, Any], width: int = THUMB_W, height: int = THUMB_H) -> np.ndarray | None:
    """RGB ``(height, width, 3)`` uint8 from a camera event's ``rgb_jpeg_b64``; None if absent."""
    import cv2  # lazy: only the camera needs it

    b64 = camera_data.get("rgb_jpeg_b64")
    if not b64:
        return None
    buf = np.frombuffer(base64.b64decode(b64), np.uint8)
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if bgr is None:
        return None
    small = cv2.resize(bgr, (width, height), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(small, cv2.COLOR_BGR2RGB)


def thumbnail_record(event: dict[str, Any]) -> CameraThumbnail:
    """The :class:`CameraThumbnail` record of a ``camera`` event."""
    rgb = decode_thumbnail(event.get("data") or {})
    height, width = (rgb.shape[0], rgb.shape[1]) if rgb is not None else (0, 0)
    return CameraThumbnail(float(event["t_lab"]), int(event["seq"]), width, height, None if rgb is None else np.ascontiguousarray(rgb, np.uint8).tobytes())


def thumbnail_pixels(record: CameraThumbnail) -> np.ndarray | None:
    """The record's RGB pixels as a ``(height, width, 3)`` uint8 array (None: no frame)."""
    if record.rgb is None:
        return None
    return np.frombuffer(record.rgb, np.uint8).reshape(record.height, record.width, 3)
