"""The latest RGB frame of the lab camera, drawn with half-block characters."""

from __future__ import annotations

from typing import Any

import numpy as np
from rich.console import Console, ConsoleOptions, RenderResult
from rich.segment import Segment
from rich.text import Text
from textual.widget import Widget

from labconsole.app.camera import fit, half_block_lines


class _HalfBlocks:
    """A Rich renderable that scales an RGB image to the space it is given."""

    def __init__(self, rgb: np.ndarray) -> None:
        self.rgb = rgb

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        height = options.height or options.max_height
        image = fit(self.rgb, options.max_width, height)
        pad = (options.max_width - image.shape[1]) // 2
        for row in half_block_lines(image):
            if pad > 0:
                yield Segment(" " * pad)
            yield from row
            yield Segment.line()


class CameraView(Widget):
    """RGB of the last ``camera`` event (the Observer's view of the bench)."""

    DEFAULT_CSS = """
    CameraView { content-align: center middle; }
    """

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.border_title = "Camera"
        self.rgb: np.ndarray | None = None
        self.caption = ""

    def show(self, rgb: np.ndarray | None, t_lab: float | None = None) -> None:
        self.rgb = rgb
        self.border_subtitle = f"t = {t_lab:.1f} s" if t_lab is not None else ""
        self.refresh()

    def render(self):
        if self.rgb is None:
            return Text("no frame yet", style="italic")
        return _HalfBlocks(self.rgb)
