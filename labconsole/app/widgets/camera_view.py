"""The latest RGB frame of the lab camera, drawn with half-block characters."""

from __future__ import annotations

from typing import Any

import numpy as np
from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip
from textual.widget import Widget

from labconsole.app.camera import fit, half_block_lines


class CameraView(Widget):
    """RGB of the last ``camera`` event (the Observer's view of the bench).

    The frame is scaled and turned into strips once per frame and size: repainting the screen
    around it costs nothing here.
    """

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.border_title = "Camera"
        self.rgb: np.ndarray | None = None
        self._frame = 0
        self._cache: tuple[tuple[int, int, int], list[Strip]] | None = None

    def show(self, rgb: np.ndarray | None, t_lab: float | None = None) -> None:
        self.rgb = rgb
        self._frame += 1
        self.border_subtitle = f"t = {t_lab:.1f} s" if t_lab is not None else ""
        self.refresh()

    def _strips(self) -> list[Strip]:
        width, height = self.content_size.width, self.content_size.height
        key = (self._frame, width, height)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        strips: list[Strip] = []
        if self.rgb is None or width < 2 or height < 1:
            strips = [Strip([Segment("no frame yet", Style(italic=True))])]
        else:
            image = fit(self.rgb, width, height)
            pad = (width - image.shape[1]) // 2
            top = max(0, (height - image.shape[0] // 2) // 2)
            strips = [Strip([])] * top
            for row in half_block_lines(image):
                strips.append(Strip([Segment(" " * pad), *row]) if pad > 0 else Strip(row))
        self._cache = (key, strips)
        return strips

    def render_line(self, y: int) -> Strip:
        strips = self._strips()
        strip = strips[y] if y < len(strips) else Strip([])
        return strip.extend_cell_length(self.content_size.width, self.rich_style)
