"""What the run screen shows, folded from the event stream; no Textual in here.

The live run and the replay feed the same events through :meth:`TrialModel.apply`, so the
replay shows exactly what the live console showed. Widgets draw from the model; the model never
touches a widget.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from labconsole.runtime.series import SensorSeries

#: Event types the event log shows (sensor, camera and state would drown it).
LOGGED = frozenset({"trial.start", "dispatch", "checkpoint", "memory", "trial.end", "log", "assistance"})


@dataclass(frozen=True)
class GateEntry:
    """One line of the Gate pane: a verdict or a decision, with the step it belongs to."""

    step: int
    kind: str  # "verdict" | "decision"
    data: dict[str, Any]


@dataclass(frozen=True)
class LogEntry:
    t_lab: float
    type: str
    text: str
    level: str = "info"  # info | warning | error | success


@dataclass
class TrialModel:
    """The fold of one trial's events: latest state, proposal, verdicts, experience, series."""

    start: dict[str, Any] | None = None
    state: dict[str, Any] | None = None
    prev_state: dict[str, Any] | None = None
    proposal: dict[str, Any] | None = None
    proposal_step: int = 0
    gate: list[GateEntry] = field(default_factory=list)
    experience: list[dict[str, Any]] = field(default_factory=list)
    retrieval_step: int | None = None
    series: SensorSeries = field(default_factory=SensorSeries)
    camera: dict[str, Any] | None = None
    camera_seq: int | None = None
    log: list[LogEntry] = field(default_factory=list)
    checkpoint: dict[str, Any] | None = None
    result: dict[str, Any] | None = None
    t_lab: float = 0.0
    step: int = 0
    seq: int = -1
    events: int = 0
    #: The trial's running model cost: tokens (prompt and completion) and requests so far.
    llm_tokens: int = 0
    llm_requests: int = 0

    def apply(self, event: dict[str, Any]) -> set[str]:
        """Fold one event in; returns the parts that changed (``state``, ``proposal``, ``gate``,
        ``experience``, ``series``, ``camera``, ``log``, ``status``)."""
        t, data = event["type"], event.get("data") or {}
        self.events += 1
        self.seq = event.get("seq", self.seq)
        self.step = event.get("step", self.step)
        self.t_lab = float(event.get("t_lab", self.t_lab))
        changed = {"status"}
        if t == "trial.start":
            self.start = data
            changed.add("start")
        elif t == "state":
            self.prev_state, self.state = self.state, data
            changed.add("state")
        elif t == "proposal":
            self.proposal, self.proposal_step = data, event.get("step", 0)
            changed.add("proposal")
        elif t == "gate":
            self.gate.append(GateEntry(event.get("step", 0), "verdict", data))
            changed.add("gate")
        elif t == "decision":
            self.gate.append(GateEntry(event.get("step", 0), "decision", data))
            changed.add("gate")
        elif t == "retrieval":
            self.experience, self.retrieval_step = list(data.get("experience", [])), event.get("step", 0)
            changed.add("experience")
        elif t == "camera":
            self.camera, self.camera_seq = data, event.get("seq")
            changed.add("camera")
        elif t == "checkpoint":
            self.checkpoint = data
        elif t == "llm":
            self.llm_tokens += int(data.get("prompt_tokens") or 0) + int(data.get("completion_tokens") or 0)
            self.llm_requests += 1
        elif t == "trial.end":
            self.result = data
        if self.series.observe(event):
            changed.add("series")
        if t in LOGGED:
            self.log.append(LogEntry(self.t_lab, t, summarise(event), _level(event)))
            changed.add("log")
        return changed


def fold(events: list[dict[str, Any]]) -> TrialModel:
    """The model after ``events`` (the replay's way to jump anywhere)."""
    model = TrialModel()
    for e in events:
        model.apply(e)
    return model


def _level(event: dict[str, Any]) -> str:
    t, data = event["type"], event.get("data") or {}
    if t == "dispatch" and not data.get("ok"):
        return "error"
    if t == "log":
        return str(data.get("level", "info"))
    if t == "trial.end":
        return "success" if data.get("success") else "warning"
    if t == "assistance":
        return {"done": "success", "cannot": "warning"}.get(str(data.get("answer")), "info")
    return "info"


def summarise(event: dict[str, Any]) -> str:
    """One readable line for the event log (see :mod:`labconsole.event_text`)."""
    from labconsole.event_text import summarise as readable

    return readable(event)
