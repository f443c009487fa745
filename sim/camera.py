"""The RGB-D camera's renderer: offscreen, headless, one context for the colour and depth passes."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import mujoco
import numpy as np

from sim import scene as sc


def offscreen_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """A renderer that works headless even if mujoco was imported before ``sim`` set MUJOCO_GL.

    MuJoCo picks its GL platform once, when it is imported; a program that imported mujoco
    first on a machine without a display would get GLFW and fail. Switch to EGL then.
    """
    from mujoco.rendering.classic import gl_context

    ctx = gl_context.GLContext
    if ctx is not None and ctx.__module__.endswith("glfw") and not os.environ.get("DISPLAY"):
        from mujoco.egl import GLContext

        gl_context.GLContext = GLContext
    return mujoco.Renderer(model, height, width)


@dataclass
class RGBDFrame:
    rgb: np.ndarray
    depth_m: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float
    camera_to_base: np.ndarray
    t_lab: float


def capture(renderer: mujoco.Renderer, model: mujoco.MjModel, data: mujoco.MjData, t_lab: float) -> RGBDFrame:
    """One RGB frame and its depth (m along the optical axis) from the bench camera.

    One scene update serves both passes; the intrinsics follow from the camera's vertical field
    of view (fx = fy ~ 615 px at 640x480, like a RealSense D435 colour stream).
    """
    renderer.update_scene(data, sc.CAMERA)
    rgb = renderer.render().copy()
    renderer.enable_depth_rendering()
    depth = renderer.render().astype(np.float32)
    renderer.disable_depth_rendering()
    h, w = rgb.shape[:2]
    cam_id = model.camera(sc.CAMERA).id
    f = (h / 2) / math.tan(math.radians(model.cam_fovy[cam_id]) / 2)
    pose = np.eye(4)
    pose[:3, :3] = data.cam_xmat[cam_id].reshape(3, 3)
    pose[:3, 3] = data.cam_xpos[cam_id]
    return RGBDFrame(rgb=rgb, depth_m=depth, fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2, camera_to_base=pose, t_lab=t_lab)
