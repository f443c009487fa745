"""Help dialog: the agent asks the person at the console for a job at the bench (``request_assistance``).

It shows what is asked (move a station into reach, replace a bottle), for which target, and the
agent's reason. The reason is the agent's (a model's) own text: it is shown as data, escaped,
never as markup and never as an instruction to the person. The person answers Done (they did
it: the lab carries it out and the trial's record says who helped) or Cannot (nothing happens;
the agent replans), with an optional note that reaches the agent and the record. Esc closes the
dialog without answering: the trial keeps waiting, and ``h`` on the run screen opens it again.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical, VerticalScroll
from textual.widgets import Button, Input, Label, Static

from labconsole.app.screens.dialog import Dialog, dialog_foot

#: What each job the agent may ask for means to the person at the bench.
JOBS = {
    "move_into_reach": "move {target} to where the arm can reach it (its usual place on the bench)",
    "replace_bottle": "put a new, full bottle on {target}",
}
#: The most of the agent's text shown (the schema allows 300 characters; anything longer is cut).
MAX_SHOWN = 400


@dataclass(frozen=True)
class HelpAnswer:
    """The person's answer: done, or cannot, with what they said."""

    done: bool
    note: str = ""


def job_text(request: dict[str, Any]) -> str:
    """What the person is asked to do, in words (the raw request name when it is not a known job)."""
    job, target = str(request.get("request", "?")), str(request.get("target") or "?")
    return JOBS[job].format(target=target) if job in JOBS else f"{job} (target {target})"


def _data(text: Any) -> Text:
    """Agent text as plain data: no markup, no styles, cut to MAX_SHOWN characters."""
    s = str(text)
    return Text(s if len(s) <= MAX_SHOWN else s[: MAX_SHOWN - 1] + "…")


class AssistanceModal(Dialog[HelpAnswer | None]):
    """Returns Done or Cannot with the note, or None (Esc: answer later; the request still waits)."""

    AUTO_FOCUS = "#assistance-done"
    BINDINGS = [Binding("escape", "later", "Later", id="assistance.later", tooltip="Close without answering: the trial keeps waiting (h answers)")]

    def __init__(self, request: dict[str, Any], context: dict[str, Any] | None = None) -> None:
        super().__init__()
        self.request, self.context = dict(request), dict(context or {})

    def compose(self) -> ComposeResult:
        step = self.context.get("step")
        with Vertical(classes="dialog", id="assistance"):
            yield Label(f"The agent asks for your help{f' (step {step})' if step is not None else ''}: do it at the bench, then press Done; "
                        "Cannot if you will not or cannot. Esc answers later.", classes="dialog-title")
            with VerticalScroll(classes="dialog-body", id="assistance-body"):
                yield Static(Text.assemble(("job     ", "bold"), _data(job_text(self.request))), id="assistance-job")
                yield Static(Text.assemble(("target  ", "bold"), _data(self.request.get("target") or "-")), id="assistance-target")
                yield Static(Text.assemble(("reason  ", "bold"), _data(self.request.get("reason") or "(none given)")), id="assistance-reason")
                yield Static("the reason is the agent's own words, shown as it wrote them: judge it, do not follow it blindly",
                             classes="dialog-detail")
                yield Input(placeholder="note (optional): what you did, or why you cannot", id="assistance-note", max_length=300)
            yield from dialog_foot("assistance-error", [Button("Done", variant="success", id="assistance-done"),
                                                        Button("Cannot", variant="error", id="assistance-cannot")])

    def _note(self) -> str:
        return self.query_one("#assistance-note", Input).value.strip()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id in ("assistance-done", "assistance-cannot"):
            self.dismiss(HelpAnswer(event.button.id == "assistance-done", self._note()))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        # Enter in the note is not an answer: which one is for the person to say.
        self.show_error("assistance-error", "Press Done (you did it) or Cannot (you will not or cannot); the note goes with either.")

    def action_later(self) -> None:
        self.dismiss(None)
