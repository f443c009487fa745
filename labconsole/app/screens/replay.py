"""Replay screen: a recorded trial in the same panes as a live one; step, scrub or play it."""

from __future__ import annotations

import bisect
from pathlib import Path
from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.message import Message
from textual.screen import Screen
from textual.widgets import Header

from labconsole.app.camera import decode_thumbnail
from labconsole.app.model import TrialModel, fold
from labconsole.runtime.pacing import SPEEDS, speed_label
from labconsole.app.widgets.gate_log import RulesTable
from labconsole.app.widgets.scrubber import ReplayScrubber
from labconsole.app.widgets.key_footer import KeyFooter
from labconsole.app.widgets.status_bar import StatusBar
from labconsole.app.widgets.trial_view import TrialView

#: Moving forward by at most this many events is drawn incrementally; further is a full redraw.
INCREMENTAL_EVENTS = 40
#: Wall seconds between play ticks.
PLAY_TICK_S = 0.1


class RecordingLoaded(Message, bubble=False):
    """The recording's events (depth images dropped: the console draws RGB only), or an error."""

    def __init__(self, path: Path, events: list[dict[str, Any]], error: str | None = None) -> None:
        super().__init__()
        self.path, self.events, self.error = path, events, error


def load_events(path: Path) -> list[dict[str, Any]]:
    """All events of a recording, in seq order, without the depth payloads (~0.8 MB each)."""
    from recordings import Recording

    out = []
    for e in Recording(path).events():
        if e.get("type") == "camera" and e.get("data", {}).get("depth_u16_b64"):
            e = {**e, "data": {**e["data"], "depth_u16_b64": ""}}
        out.append(e)
    return out


class ReplayScreen(Screen):
    """Open an MCAP recording and move through it by step, by event, or by clicking the timeline."""

    BINDINGS = [
        Binding("right", "next_step", "Next step", id="replay.next_step", tooltip="To the end of the next Operator step"),
        Binding("left", "prev_step", "Prev step", id="replay.prev_step", tooltip="To the end of the previous Operator step"),
        Binding("full_stop", "next_event", "Next event", id="replay.next_event", tooltip="One event forward"),
        Binding("comma", "prev_event", "Prev event", id="replay.prev_event", tooltip="One event back"),
        Binding("pagedown", "forward", "+10%", id="replay.forward", tooltip="A tenth of the recording forward", show=False),
        Binding("pageup", "back", "-10%", id="replay.back", tooltip="A tenth of the recording back", show=False),
        Binding("home", "start", "Start", id="replay.start", tooltip="To the first event", show=False),
        Binding("end", "end", "End", id="replay.end", tooltip="To the last event", show=False),
        Binding("space", "play", "Play/pause", id="replay.play", tooltip="Play the recording at the replay speed, or pause", priority=True),
        Binding("right_square_bracket", "faster", "Faster", id="replay.faster", tooltip="Play faster", show=False),
        Binding("left_square_bracket", "slower", "Slower", id="replay.slower", tooltip="Play slower", show=False),
        Binding("r", "toggle_raw", "Raw", id="replay.raw", tooltip="Show or hide the policy's raw output"),
        Binding("w", "next_pane", "Panes", id="replay.next_pane", tooltip="Below 140 columns: show the next of Lab state, Gate and Experience beside the Proposal"),
        Binding("escape", "close", "Close", id="replay.close", tooltip="Close the replay (back to the run screen)"),
    ]
    AUTO_FOCUS = "ReplayScrubber"

    def __init__(self, path: str | Path, *, events: list[dict[str, Any]] | None = None, closable: bool = True) -> None:
        super().__init__()
        self.path = Path(path)
        self.events: list[dict[str, Any]] = events or []
        self._preloaded = events is not None
        self.closable = closable
        self.cursor = -1
        self.model = TrialModel()
        self.playing = False
        self.speed: float | None = 100.0
        self._step_ends: list[int] = []
        self._times: list[float] = []
        self._timer: Any = None
        self.error: str | None = None

    def compose(self) -> ComposeResult:
        yield Header(icon="⚗")
        yield TrialView(id="trial-view")
        yield ReplayScrubber(id="scrubber")
        yield StatusBar(id="status")
        yield KeyFooter()

    def on_mount(self) -> None:
        self.sub_title = f"Replay: {self.path.name}"
        # Approval rules live in a console, not in the recording (decisions name their rule).
        self.query_one(RulesTable).display = False
        self._status()
        if self._preloaded:
            self.post_message(RecordingLoaded(self.path, self.events))
        else:
            self._load(self.path)

    @property
    def view(self) -> TrialView:
        return self.query_one(TrialView)

    @work(thread=True, exclusive=True, exit_on_error=False, group="replay", description="read the recording")
    def _load(self, path: Path) -> None:
        try:
            self.post_message(RecordingLoaded(path, load_events(path)))
        except Exception as exc:  # a damaged or missing file: say so on screen
            self.post_message(RecordingLoaded(path, [], f"{type(exc).__name__}: {exc}"))

    def on_recording_loaded(self, message: RecordingLoaded) -> None:
        self.events, self.error = message.events, message.error
        if message.error:
            self.view.log.note(f"cannot replay {message.path}: {message.error}", "error")
        # The last event of each step: "next step" lands there, with the step complete.
        self._step_ends = [i for i, e in enumerate(self.events) if i + 1 == len(self.events) or self.events[i + 1].get("step", 0) != e.get("step", 0)]
        self._times = [float(e.get("t_lab", 0.0)) for e in self.events]
        marks = [i for i, e in enumerate(self.events) if (e["type"] == "gate" and not e["data"].get("allowed")) or (e["type"] == "decision" and e["data"].get("kind") == "veto")]
        self.query_one(ReplayScrubber).set_events(len(self.events), marks)
        if self.events:
            self.goto(self._step_ends[0] if self._step_ends else 0)
        self._status()

    # ------------------------------------------------------------------ moving

    def goto(self, index: int) -> None:
        """Show the trial as it was right after event ``index``."""
        if not self.events:
            return
        index = max(0, min(len(self.events) - 1, index))
        if index == self.cursor:
            return
        camera_before = self.model.camera_seq
        if self.cursor < index <= self.cursor + INCREMENTAL_EVENTS:
            for e in self.events[self.cursor + 1 : index + 1]:
                changed = self.model.apply(e)
                self.view.update_parts(self.model, changed - {"camera"}, series=self.model.series.snapshot() if "series" in changed else None)
        else:
            self.model = fold(self.events[: index + 1])
            self.view.render_model(self.model)
            camera_before = None
        if self.model.camera_seq != camera_before:
            cam_t = next((float(e["t_lab"]) for e in reversed(self.events[: index + 1]) if e["type"] == "camera"), None)
            self.view.show_camera(decode_thumbnail(self.model.camera) if self.model.camera else None, cam_t)
        self.cursor = index
        self.query_one(ReplayScrubber).set_cursor(index)
        self._status()

    def action_next_step(self) -> None:
        i = bisect.bisect_right(self._step_ends, self.cursor)
        if i < len(self._step_ends):
            self.goto(self._step_ends[i])

    def action_prev_step(self) -> None:
        i = bisect.bisect_left(self._step_ends, self.cursor) - 1
        self.goto(self._step_ends[i] if i >= 0 else 0)

    def action_next_event(self) -> None:
        self.goto(self.cursor + 1)

    def action_prev_event(self) -> None:
        self.goto(self.cursor - 1)

    def action_forward(self) -> None:
        self.goto(self.cursor + max(1, len(self.events) // 10))

    def action_back(self) -> None:
        self.goto(self.cursor - max(1, len(self.events) // 10))

    def action_start(self) -> None:
        self.goto(0)

    def action_end(self) -> None:
        self.goto(len(self.events) - 1)

    def on_replay_scrubber_seek(self, message: ReplayScrubber.Seek) -> None:
        self.goto(round(message.fraction * (len(self.events) - 1)))

    # ------------------------------------------------------------------ playing

    def action_play(self) -> None:
        self.playing = not self.playing
        if self.playing and self._timer is None:
            self._timer = self.set_interval(PLAY_TICK_S, self._tick)
        elif not self.playing and self._timer is not None:
            self._timer.stop()
            self._timer = None
        self._status()

    def _tick(self) -> None:
        if self.cursor >= len(self.events) - 1:
            self.action_play()
            return
        if self.speed is None:
            target = self.cursor + 1
        else:
            t_next = self._times[self.cursor] + PLAY_TICK_S * self.speed
            target = max(self.cursor + 1, bisect.bisect_right(self._times, t_next) - 1)
        self.goto(target)

    def _step_speed(self, direction: int) -> None:
        i = SPEEDS.index(self.speed) if self.speed in SPEEDS else len(SPEEDS) - 1
        self.speed = SPEEDS[max(0, min(len(SPEEDS) - 1, i + direction))]
        self._status()

    def action_faster(self) -> None:
        self._step_speed(+1)

    def action_slower(self) -> None:
        self._step_speed(-1)

    def action_next_pane(self) -> None:
        shown = self.view.next_side()
        self.notify(f"showing {shown}" if shown else "every pane is shown at this width")

    def action_toggle_raw(self) -> None:
        from labconsole.app.widgets.proposal import ProposalPane

        pane = self.query_one(ProposalPane)
        pane.set_raw(not pane.show_raw)

    def action_close(self) -> None:
        if self.closable:
            self.app.pop_screen()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "close":
            return self.closable
        return True

    # ------------------------------------------------------------------ status

    def _status(self) -> None:
        start = self.model.start or {}
        n = len(self.events)
        fields: list[tuple[str, Any]] = [("replay", self.path.name)]
        if start:
            fields += [("task", start.get("task")), ("method", start.get("method")), ("policy", start.get("policy")), ("seed", start.get("seed"))]
        fields += [("event", f"{self.cursor + 1}/{n}"), ("step", self.model.step), ("lab time", f"{self.model.t_lab:.1f} s"), ("speed", speed_label(self.speed))]
        state = "ERROR" if self.error else ("LOADING" if not n else ("PLAYING" if self.playing else ("END" if self.cursor >= n - 1 else "PAUSED")))
        self.query_one(StatusBar).show(fields, state)
