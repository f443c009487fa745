"""Ask for an MCAP recording to replay: the recent ones to pick from, or a path to type."""

from __future__ import annotations

import time
from pathlib import Path

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.widgets import Button, Input, Label, OptionList
from textual.widgets.option_list import Option

from labconsole.app.screens.dialog import Dialog, dialog_foot


def _describe(path: Path) -> str:
    try:
        st = path.stat()
    except OSError:
        return str(path)
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(st.st_mtime))
    return f"{when}  {path.name}  ({st.st_size / 1e6:.1f} MB)  {path.parent}"


class OpenRecordingScreen(Dialog[Path | None]):
    """Returns the path of an existing file (a pick from the list, or Enter on the path) or None (Esc).

    Args:
        initial: The path to start the input with.
        recent: Recordings to offer, newest first (the console's recordings folders).
    """

    BINDINGS = [Binding("escape", "cancel", "Cancel", id="open_recording.cancel", tooltip="Close without opening a recording")]

    def __init__(self, initial: str = "", recent: list[Path] | None = None) -> None:
        super().__init__()
        self.initial = initial
        self.recent = list(recent or [])

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog", id="open-recording"):
            yield Label("Replay a recording: pick a recent one, or type the path of a .mcap file (Enter opens, Esc cancels)", classes="dialog-title")
            if self.recent:
                yield OptionList(*[Option(_describe(p), id=str(i)) for i, p in enumerate(self.recent)], id="recent")
            else:
                yield Label("no recordings in the console's recordings folders yet", classes="dialog-detail")
            yield Input(self.initial, placeholder="runs/ph-s1-3f2a9c.mcap", id="recording-path")
            yield from dialog_foot("recording-error", [Button("Open", variant="primary", id="recording-open"), Button("Cancel", id="recording-cancel")])

    def on_mount(self) -> None:
        super().on_mount()
        if self.recent:
            self.query_one("#recent", OptionList).focus()

    def _open(self, text: str) -> None:
        path = Path(text.strip()).expanduser()
        if not text.strip():
            self.show_error("recording-error", "give the path of a .mcap recording, or pick one above", self.query_one("#recording-path"))
            return
        if not path.is_file():
            self.show_error("recording-error", f"{path}: no such file", self.query_one("#recording-path"))
            return
        self.dismiss(path)

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        path = self.recent[int(event.option.id or 0)]
        self.query_one("#recording-path", Input).value = str(path)
        self._open(str(path))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self._open(event.value)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "recording-open":
            self._open(self.query_one("#recording-path", Input).value)
        else:
            self.dismiss(None)

    def action_cancel(self) -> None:
        self.dismiss(None)
