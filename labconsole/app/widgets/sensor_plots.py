"""Live plots of pH, EC and balance mass over lab time (textual-plotext)."""

from __future__ import annotations

from typing import Any

from textual.containers import Horizontal
from textual_plotext import PlotextPlot

from labconsole.runtime.series import SeriesSnapshot

#: Plots fewer rows high than this leave out their title and x label (compact layout).
SHORT_ROWS = 14
#: Plots fewer rows high than this also leave out the x ticks (the border gives the time span).
TINY_ROWS = 9
#: (quantity, title, y label)
PLOTS = (("ph", "pH", "pH"), ("ec_us_cm", "EC", "uS/cm"), ("balance_g", "Balance", "g"))


class QuantityPlot(PlotextPlot):
    """One quantity over lab time; an optional target band (e.g. pH 5.0 +- 0.2)."""

    def __init__(self, quantity: str, title: str, unit: str, **kw: Any) -> None:
        super().__init__(**kw)
        self.quantity, self.title, self.unit = quantity, title, unit
        self.border_title = title
        self.target: tuple[float, float] | None = None
        self._points: list[tuple[float, float]] = []
        self._version = 0
        self._cached: tuple[Any, Any] | None = None  # (key, rendered text)

    def on_mount(self) -> None:
        super().on_mount()
        self._draw()

    def set_points(self, points: list[tuple[float, float]]) -> None:
        if points == self._points:
            return
        self._points = points
        self._draw()

    def _draw(self) -> None:
        plt = self.plt
        plt.clear_data()
        plt.clear_figure()
        # A short plot (the compact layout) spends no rows on a title or an axis label: the
        # latest value goes in the border, the x axis is lab time in s as the border says.
        short = 0 < self.size.height < SHORT_ROWS
        tiny = 0 < self.size.height < TINY_ROWS
        if not short:
            plt.xlabel("lab time (s)")
        self.border_subtitle = "lab time (s)" if short else ""
        if tiny:
            plt.xfrequency(0)  # three rows of data instead of one
            plt.yfrequency(2)
        if self._points:
            xs = [p[0] for p in self._points]
            ys = [p[1] for p in self._points]
            if tiny:
                self.border_subtitle = f"lab time {xs[0]:.0f}-{xs[-1]:.0f} s"
            if self.target is not None:
                centre, tol = self.target
                plt.hline(centre + tol, "green")
                plt.hline(centre - tol, "green")
            plt.plot(xs, ys, marker="braille")
            unit = "" if self.unit == self.title else f" {self.unit}"
            latest = f"{self.title} {ys[-1]:.2f}{unit}"
            if short:
                self.border_title = latest
            else:
                self.border_title = self.title
                plt.title(latest)
        else:
            self.border_title = self.title
            if not short:
                plt.title(f"{self.title}: no reading yet")
        self._version += 1
        self.refresh()

    def on_resize(self) -> None:
        shape = (0 < self.size.height < SHORT_ROWS, 0 < self.size.height < TINY_ROWS)
        if shape != getattr(self, "_shape", None):
            self._shape = shape
            self._draw()

    def render(self):
        # Plotext builds the whole figure in Python (milliseconds per plot): build it when the
        # data, size or theme changed, not on every repaint of the screen around it.
        key = (self._version, self.size, self.app.theme)
        if self._cached is None or self._cached[0] != key:
            self._cached = (key, super().render())
        return self._cached[1]


class SensorPlots(Horizontal):
    """pH, EC and balance side by side."""

    def compose(self):
        for q, title, unit in PLOTS:
            yield QuantityPlot(q, title, unit, id=f"plot-{q.replace('_', '-')}")

    def set_goal(self, goal: dict[str, Any] | None) -> None:
        goal = goal or {}
        ph = self.query_one("#plot-ph", QuantityPlot)
        ph.target = (goal["target_ph"], goal.get("ph_tolerance", 0.2)) if goal.get("target_ph") is not None else None
        ec = self.query_one("#plot-ec-us-cm", QuantityPlot)
        ec.target = (goal["target_ec_us_cm"], goal.get("ec_tolerance_us_cm", 30.0)) if goal.get("target_ec_us_cm") is not None else None

    def show(self, snapshot: SeriesSnapshot) -> None:
        for plot in self.query(QuantityPlot):
            plot.set_points(snapshot.points.get(plot.quantity, []))
