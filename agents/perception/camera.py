"""Camera events: an RGB-D frame as the JSON payload of docs/contracts.md."""

from __future__ import annotations

import base64
from typing import Any

import cv2
import numpy as np

from agents.lab_interface import RGBDFrame

JPEG_QUALITY = 85


def camera_payload(frame: RGBDFrame) -> dict[str, Any]:
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise ValueError("could not JPEG-encode the RGB frame")
    depth_mm = np.clip(np.nan_to_num(frame.depth_m * 1000.0, nan=0.0, posinf=0.0), 0, 65535).astype("<u2")
    h, w = frame.depth_m.shape
    return {
        "frame_id": "rgbd_camera",
        "width": int(w),
        "height": int(h),
        "rgb_jpeg_b64": base64.b64encode(jpeg.tobytes()).decode("ascii"),
        "depth_u16_b64": base64.b64encode(depth_mm.tobytes()).decode("ascii"),
        "fx": float(frame.fx),
        "fy": float(frame.fy),
        "cx": float(frame.cx),
        "cy": float(frame.cy),
    }
