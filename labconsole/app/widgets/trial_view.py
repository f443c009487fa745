"""The trial as the run and replay screens show it: four panes above, plots, events and camera below."""

from __future__ import annotations

from typing import Any

import numpy as np
from textual.containers import Container, Horizontal

from labconsole.app.camera import decode_thumbnail
from labconsole.app.model import TrialModel
from labconsole.runtime.series import SeriesSnapshot
from labconsole.app.widgets.camera_view import CameraView
from labconsole.app.widgets.event_log import EventLog
from labconsole.app.widgets.experience import ExperiencePane
from labconsole.app.widgets.gate_log import GateLog, GatePane
from labconsole.app.widgets.lab_state import LabStatePane
from labconsole.app.widgets.proposal import ProposalPane
from labconsole.app.widgets.sensor_plots import SensorPlots


#: The panes a narrow terminal shows one at a time beside the Proposal, in the order ``w`` cycles
#: them (a compact one keeps Lab state and switches between Gate and Experience).
SIDE_PANES = ("state", "gate", "experience")
_SIDE_IDS = {"state": "lab-state", "gate": "gate", "experience": "experience"}
_SIDE_TITLES = {"state": "Lab state", "gate": "Gate", "experience": "Experience"}


class TrialView(Container):
    """Draws a :class:`TrialModel`: incrementally while a trial runs, in full when replay jumps.

    On a terminal narrower than the wide layout not every pane fits beside the Proposal; which
    one shows is ``side`` (the class ``-side-<name>``, see app.tcss), and :meth:`next_side`
    moves on to the next.
    """

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.side = "gate"
        self.add_class("-side-gate")

    def switchable(self) -> tuple[str, ...]:
        """The panes that take turns at the current width (none in the wide layout)."""
        screen = self.screen
        if screen.has_class("-narrow"):
            return SIDE_PANES
        if screen.has_class("-compact"):
            return ("gate", "experience")
        return ()

    def next_side(self) -> str | None:
        """Show the next switchable pane; returns its title (None: every pane is shown)."""
        panes = self.switchable()
        if not panes:
            return None
        current = self.side if self.side in panes else panes[0]
        self.show_side(panes[(panes.index(current) + 1) % len(panes)])
        return _SIDE_TITLES[self.side]

    def show_side(self, name: str) -> None:
        """Make ``name`` (``state``, ``gate`` or ``experience``) the pane shown beside the Proposal."""
        self.remove_class(f"-side-{self.side}")
        self.side = name
        self.add_class(f"-side-{name}")
        self._hint()

    def on_resize(self) -> None:
        self._hint()
        self.fit_rows()

    def fit_rows(self) -> None:
        """Split the height between the panes and the plots (app.tcss) while both get their
        minimum; on a shorter terminal give each its minimum and let the view scroll.

        (Textual gives every ``fr`` child of a scrolling container the whole visible height, so
        the view scrolls only when it must, with fixed heights.)
        """
        panes, lower = self.query_one("#panes"), self.query_one("#lower")
        need = sum(int(w.styles.min_height.value) if w.styles.min_height else 0 for w in (panes, lower))
        short = 0 < self.size.height < need
        if short == (self.styles.overflow_y == "auto"):
            return
        if short:
            for w in (panes, lower):
                w.styles.height = int(w.styles.min_height.value)
            self.styles.overflow_y = "auto"
        else:
            for w in (panes, lower):
                w.styles.height = None
            self.styles.overflow_y = "hidden"

    def _hint(self) -> None:
        # Where panes take turns, their border says how to get to the others.
        panes = self.switchable()
        for name in SIDE_PANES:
            pane = self.query_one(f"#{_SIDE_IDS[name]}")
            pane.border_subtitle = "w: next pane" if name in panes else ""

    def compose(self):
        with Horizontal(id="panes"):
            yield LabStatePane(id="lab-state")
            yield ProposalPane(id="proposal")
            yield GatePane(id="gate")
            yield ExperiencePane(id="experience")
        with Horizontal(id="lower"):
            yield SensorPlots(id="plots")
            yield EventLog(id="event-log")
            yield CameraView(id="camera")

    # ------------------------------------------------------------------ incremental (live)

    gate_shown = 0  # entries of model.gate / model.log already written to the logs
    log_shown = 0

    def update_parts(self, model: TrialModel, changed: set[str], *, series: SeriesSnapshot | None = None) -> None:
        """Redraw what ``changed`` names (changes may have piled up since the last call); gate
        and log entries not shown yet are appended."""
        if "state" in changed:
            self.query_one(LabStatePane).show_state(model.state, model.prev_state)
        if "proposal" in changed:
            self.query_one(ProposalPane).show(model.proposal, model.proposal_step)
        if "gate" in changed:
            log = self.query_one(GateLog)
            for entry in model.gate[self.gate_shown :]:
                log.entry(entry)
                if entry.kind == "decision" and entry.data.get("kind") == "edit" and entry.step == model.proposal_step:
                    # The Proposal pane shows what was dispatched, not what was proposed.
                    self.query_one(ProposalPane).set_edited(entry.data.get("action"), str(entry.data.get("by", "")))
            self.gate_shown = len(model.gate)
        if "experience" in changed:
            self.query_one(ExperiencePane).show(model.experience, model.retrieval_step)
        if "log" in changed:
            events = self.query_one(EventLog)
            for entry in model.log[self.log_shown :]:
                events.entry(entry)
            self.log_shown = len(model.log)
        if "series" in changed and series is not None:
            self.query_one(SensorPlots).show(series)
        if model.start is not None and "start" in changed:
            self.query_one(SensorPlots).set_goal(model.start.get("goal"))

    def show_camera(self, rgb: np.ndarray | None, t_lab: float | None) -> None:
        self.query_one(CameraView).show(rgb, t_lab)

    # ------------------------------------------------------------------ in full (replay, reset)

    def render_model(self, model: TrialModel, camera_event_t: float | None = None) -> None:
        """Draw everything from ``model`` (after a jump in the replay)."""
        self.query_one(SensorPlots).set_goal((model.start or {}).get("goal"))
        self.query_one(LabStatePane).show_state(model.state, model.prev_state)
        proposal = self.query_one(ProposalPane)
        proposal.set_pending(None)
        proposal.show(model.proposal, model.proposal_step)
        edits = [g for g in model.gate if g.kind == "decision" and g.data.get("kind") == "edit" and g.step == model.proposal_step]
        proposal.set_edited(edits[-1].data.get("action") if edits else None, str(edits[-1].data.get("by", "")) if edits else "")
        self.query_one(GateLog).replace_all(model.gate)
        self.query_one(ExperiencePane).show(model.experience, model.retrieval_step)
        self.query_one(EventLog).replace_all(model.log)
        self.gate_shown, self.log_shown = len(model.gate), len(model.log)
        self.query_one(SensorPlots).show(model.series.snapshot())
        self.show_camera(decode_thumbnail(model.camera) if model.camera else None, camera_event_t)

    def clear(self) -> None:
        """Back to empty, for a new trial."""
        self.render_model(TrialModel())
        pane = self.query_one(LabStatePane)
        pane.clear()
        pane._shape = None

    @property
    def log(self) -> EventLog:  # type: ignore[override]
        return self.query_one(EventLog)

    def pane(self, cls: type[Any]) -> Any:
        return self.query_one(cls)
