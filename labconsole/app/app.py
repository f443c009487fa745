"""The Textual lab console: the run screen with its four panes and the approval step."""

from __future__ import annotations

import traceback
from typing import Any

from rich.text import Text
from textual import work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.widgets import Footer, Header, RichLog, Static

from agents.approval import ApprovalPolicy, InteractiveApprover
from agents.trial import TrialControl
from labconsole.app.messages import ApprovalRequested, LabEvent, TrialFinished
from labconsole.app.modals import EditModal, VetoModal
from labconsole.app.panes import ExperiencePane, GatePane, LabStatePane, ProposalPane


class LabConsoleApp(App):
    """Run one trial of the embedded lab with a person in the loop."""

    TITLE = "LabEvolver lab console"
    CSS_PATH = "app.tcss"
    BINDINGS = [
        Binding("a", "approve", "Approve", id="approval.approve"),
        Binding("v", "veto", "Veto", id="approval.veto"),
        Binding("e", "edit", "Edit", id="approval.edit"),
        Binding("r", "toggle_raw", "Raw output", id="proposal.raw"),
        Binding("m", "cycle_mode", "Approval mode", id="approval.mode"),
        Binding("q", "quit", "Quit", id="app.quit"),
    ]

    def __init__(self, spec: Any, approval: str = "risky", session: Any = None) -> None:
        super().__init__()
        self.spec = spec
        self.approver = InteractiveApprover(ApprovalPolicy(approval))
        self.approver.on_request = self._on_approval_request
        self.control = TrialControl()
        self.session = session
        self.pending: dict[str, Any] | None = None
        self.result: dict[str, Any] | None = None
        self.lab_time = 0.0
        self.events_seen: list[str] = []

    # ------------------------------------------------------------------ layout

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal(id="panes"):
            yield LabStatePane(id="lab-state")
            yield ProposalPane(id="proposal")
            yield GatePane(id="gate")
            yield ExperiencePane(id="experience")
        log = RichLog(id="event-log", wrap=True, markup=False)
        log.border_title = "Events"
        yield log
        yield Static(id="status")
        yield Footer()

    def on_mount(self) -> None:
        self._status()
        self.run_trial()

    def _status(self) -> None:
        s = self.spec
        text = f"task {s.goal.task} | {s.goal.text()} | method {s.method} | policy {s.policy} | seed {s.seed} | lab {s.lab_id} | lab time {self.lab_time:7.1f} s | approval {self.approver.policy.mode}"
        if self.pending is not None:
            text += " | WAITING FOR YOU"
        self.query_one("#status", Static).update(text)

    # ------------------------------------------------------------------ the trial worker

    @work(thread=True, exclusive=True, exit_on_error=False, group="trial", description="run the trial")
    def run_trial(self) -> None:
        from labconsole.wiring import Session, run_trial

        session = self.session
        own = session is None
        try:
            if own:
                session = Session(lab_id=self.spec.lab_id, profile_seed=self.spec.profile_seed, memory=self.spec.memory)
            result = run_trial(session, self.spec, approver=self.approver, subscribers=[lambda e: self.post_message(LabEvent(e))], control=self.control)
            self.post_message(TrialFinished(result.to_dict()))
        except Exception as exc:  # shown in the UI, not swallowed
            self.post_message(TrialFinished(None, f"{exc}\n{traceback.format_exc()}"))
        finally:
            if own and session is not None:
                session.close()

    def _on_approval_request(self, action: dict[str, Any], context: dict[str, Any]) -> None:
        # Called in the worker thread: hand over to the UI thread by message.
        self.post_message(ApprovalRequested(action, {k: v for k, v in context.items() if k != "state"}))

    # ------------------------------------------------------------------ messages from the worker

    def on_lab_event(self, message: LabEvent) -> None:
        e = message.event
        t, data = e["type"], e["data"]
        self.events_seen.append(t)
        self.lab_time = e["t_lab"]
        log = self.query_one("#event-log", RichLog)
        if t == "state":
            self.query_one(LabStatePane).show_state(data)
        elif t == "proposal":
            self.query_one(ProposalPane).show(data, pending=False)
        elif t == "gate":
            self.query_one(GatePane).verdict(e["step"], data)
        elif t == "decision":
            self.query_one(GatePane).decision(e["step"], data)
        elif t == "retrieval":
            self.query_one(ExperiencePane).show(data)
        if t in ("trial.start", "dispatch", "checkpoint", "memory", "trial.end"):
            log.write(Text.assemble((f"[{e['t_lab']:8.1f} s] ", "dim"), (t, "bold"), " " + _summary(t, data)))
        self._status()

    def on_approval_requested(self, message: ApprovalRequested) -> None:
        self.pending = message.action
        self.query_one(ProposalPane).show(pending=True)
        self._status()
        self.bell()

    def on_trial_finished(self, message: TrialFinished) -> None:
        log = self.query_one("#event-log", RichLog)
        self.result = message.result
        if message.error:
            log.write(Text(f"the trial stopped with an error:\n{message.error}", style="bold red"))
        else:
            r = message.result
            log.write(Text(f"trial finished: {'SUCCESS' if r['success'] else 'goal not reached'}; {r['additions']} additions, {r['gate_intercepts']} gate intercepts, {r['lab_time_s']} s lab time. Press q to quit.", style="bold green" if r["success"] else "bold yellow"))

    # ------------------------------------------------------------------ approval actions

    def action_approve(self) -> None:
        if self.pending is None:
            self.notify("nothing awaits approval", severity="warning")
            return
        self._resolve("approve")

    def action_veto(self) -> None:
        if self.pending is None:
            self.notify("nothing awaits approval", severity="warning")
            return

        def done(reason: str | None) -> None:
            if reason is not None:
                self._resolve("veto", reason=reason)

        self.push_screen(VetoModal(), done)

    def action_edit(self) -> None:
        if self.pending is None:
            self.notify("nothing awaits approval", severity="warning")
            return

        def done(action: dict[str, Any] | None) -> None:
            if action is not None:
                self._resolve("edit", action=action)

        self.push_screen(EditModal(self.pending), done)

    def _resolve(self, kind: str, action: dict[str, Any] | None = None, reason: str = "") -> None:
        self.approver.resolve(kind, action=action, reason=reason)
        self.pending = None
        self.query_one(ProposalPane).show(pending=False)
        self._status()

    def action_toggle_raw(self) -> None:
        pane = self.query_one(ProposalPane)
        pane.show_raw = not pane.show_raw
        pane.show()

    def action_cycle_mode(self) -> None:
        modes = ["always", "risky", "never"]
        policy = self.approver.policy
        policy.mode = modes[(modes.index(policy.mode) + 1) % len(modes)]
        self.notify(f"approval mode: {policy.mode}")
        self._status()

    async def action_quit(self) -> None:
        self.control.stop.set()
        self.approver.cancelled = True
        self.exit(self.result)


def _summary(t: str, data: dict[str, Any]) -> str:
    if t == "dispatch":
        act = data["action"]
        fb = {k: v for k, v in data.get("feedback", {}).items() if k not in ("tool_pose",)}
        status = "ok" if data["ok"] else f"FAULT {data.get('fault')}: {data.get('message')}"
        return f"{act.get('action')} {act.get('args', {})} -> {status} {fb} ({data.get('lab_time_s')} s)"
    if t == "checkpoint":
        return data.get("summary", "")
    if t == "memory":
        return f"{data.get('op')} {data.get('experience_id')} {data.get('reason', '')}"
    if t == "trial.start":
        return f"{data.get('goal_text')} ({data.get('method')}/{data.get('policy')}, seed {data.get('seed')})"
    if t == "trial.end":
        return f"success={data.get('success')} additions={data.get('additions')} intercepts={data.get('gate_intercepts')}"
    return ""
