"""Ask for an MCAP recording to replay."""

from __future__ import annotations

from pathlib import Path

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.widgets import Input, Label, Static

from labconsole.app.screens.dialog import Dialog


class OpenRecordingScreen(Dialog[Path | None]):
    """Returns the path of an existing file (Enter) or None (Esc)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="open_recording.cancel", tooltip="Close without opening a recording")]

    def __init__(self, initial: str = "") -> None:
        super().__init__()
        self.initial = initial

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog"):
            yield Label("Replay a recording: path to a .mcap file (Enter opens, Esc cancels)", classes="dialog-title")
            yield Input(self.initial, placeholder="runs/ph-s1-3f2a9c.mcap", id="recording-path")
            yield Static("", id="recording-error", classes="dialog-error")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        path = Path(event.value.strip()).expanduser()
        if not path.is_file():
            self.query_one("#recording-error", Static).update(f"{path}: no such file")
            return
        self.dismiss(path)

    def action_cancel(self) -> None:
        self.dismiss(None)
