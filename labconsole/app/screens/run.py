"""The run screen: one live trial of the embedded lab, with a person in the loop."""

from __future__ import annotations

import itertools
from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import DataTable, Header

from agents.safety.approval import MODES, ApprovalRule, action_hash
from labconsole.app.messages import (
    ApprovalRequested,
    ApprovalResolved,
    AssistanceAnswered,
    AssistanceRequested,
    CameraFrame,
    LabEvent,
    PreviewReady,
    SensorsUpdated,
    TrialFinished,
    TrialStarted,
    message_for,
)
from labconsole.app.model import TrialModel
from labconsole.app.screens.after_trial import AfterTrialActions
from labconsole.app.screens.assistance import AssistanceModal, HelpAnswer, job_text
from labconsole.app.screens.edit import EditModal
from labconsole.app.screens.new_trial import NewTrial, NewTrialScreen
from labconsole.app.screens.rule_editor import RuleEdit, RuleEditor
from labconsole.app.screens.veto import VetoModal
from labconsole.runtime.handle import TrialHandle, trial_state
from labconsole.runtime.launcher import TrialLauncher
from labconsole.runtime.live import suggest_rule
from labconsole.runtime.pacing import SPEEDS, speed_label
from labconsole.runtime.series import SeriesSnapshot
from labconsole.app.widgets.camera_view import CameraView
from labconsole.app.widgets.gate_log import RulesTable
from labconsole.app.widgets.proposal import ProposalPane
from labconsole.event_text import memory_label, outcome_text, progress_text, record_label
from labconsole.app.widgets.key_footer import KeyFooter
from labconsole.app.widgets.status_bar import StatusBar
from labconsole.app.widgets.trial_view import TrialView

#: Actions that need something waiting for approval.
_NEEDS_PENDING = frozenset({"approve", "veto", "edit", "like", "preview"})


class RunScreen(AfterTrialActions, Screen):
    """Four panes, plots, events, camera and the status bar for the trial that runs now."""

    BINDINGS = [
        Binding("a", "approve", "Approve", id="approval.approve", tooltip="Dispatch the pending action as proposed"),
        Binding("v", "veto", "Veto", id="approval.veto", tooltip="Refuse the pending action; a reason is required (the agent replans from it, and it becomes safety experience)"),
        Binding("e", "edit", "Edit", id="approval.edit", tooltip="Edit the pending action as JSON; the gate checks the edit again"),
        Binding("l", "like", "Approve like this", id="approval.like", tooltip="Approve, and add a rule that approves actions like this one from now on"),
        Binding("p", "preview", "Preview", id="approval.preview", tooltip="Run the pending action on a copy of the lab and show what it would do"),
        Binding("h", "answer_help", "Answer help", id="assistance.answer", tooltip="Answer the agent's request for help (done / cannot): the trial waits for it"),
        Binding("m", "cycle_mode", "Mode", id="approval.mode", tooltip="Approval mode: always (every action), risky (rules decide), never"),
        Binding("u", "new_rule", "Rule", id="approval.rules", tooltip="Add an approval rule (select one in the rules table to change or delete it)"),
        Binding("r", "toggle_raw", "Raw", id="proposal.raw", tooltip="Show or hide the policy's raw output"),
        Binding("z", "toggle_pause", "Pause/resume", id="trial.pause", tooltip="Pause at the next checkpoint, or resume"),
        Binding("x", "stop", "Stop", id="trial.stop", tooltip="Stop the trial now: nothing more is dispatched"),
        Binding("n", "new_trial", "New trial", id="trial.new", tooltip="Start another trial: task, goal, method, policy, seed, speed"),
        Binding("o", "report", "Report", id="trial.report", tooltip="Write the finished trial's report (report.md, curves, CSV) beside its recording"),
        Binding("ctrl+z", "undo_memory", "Undo memory", id="trial.undo_memory", tooltip="Undo what the last trial changed in the experience bank (after a confirmation)"),
        Binding("right_square_bracket", "faster", "Faster", id="trial.faster", tooltip="Run the lab faster (lab seconds per wall second)", show=False),
        Binding("left_square_bracket", "slower", "Slower", id="trial.slower", tooltip="Run the lab slower", show=False),
        Binding("c", "toggle_camera", "Camera", id="view.camera", tooltip="Show or hide the camera panel"),
        Binding("w", "next_pane", "Panes", id="view.next_pane", tooltip="Below 140 columns: show the next of Lab state, Gate and Experience beside the Proposal"),
    ]

    def __init__(self, spec: Any, approval: str = "risky", speed: float | None = None, *, session: Any = None,
                 script: list[dict[str, Any]] | None = None, script_pending: tuple[dict[str, Any], dict[str, Any]] | None = None,
                 plot_refresh_s: float = 0.5, view_refresh_s: float = 0.25, camera: bool = True, rules: list[ApprovalRule] | None = None,
                 lab_process: bool = True) -> None:
        super().__init__()
        self.spec = spec
        self.approval = approval
        self.speed = speed
        # Which backend runs the trials (a lab process, a thread here, a script) is its choice.
        self.trials = TrialLauncher(session=session, lab_process=lab_process, script=script, script_pending=script_pending)
        # A script draws everything at once: the screen must show it when the script returns.
        self.plot_refresh_s = 0.0 if self.trials.inline else plot_refresh_s
        self.view_refresh_s = 0.0 if self.trials.inline else view_refresh_s
        self._changed: set[str] = set()
        self._flush_queued = False  # a draw of the folded events waits in the queue
        self.camera_visible = camera
        self.live: TrialHandle | None = None
        self.model = TrialModel()
        self.rules: list[ApprovalRule] | None = list(rules) if rules is not None else None  # kept across trials
        self.state_text = ""
        self.error: str | None = None
        self._next: NewTrial | None = None
        self._like_ids = itertools.count(1)
        self._series: SeriesSnapshot | None = None
        self._series_dirty = False
        self.memory_ops: dict[str, int] = {}  # what the running trial changed in the bank, by op
        #: The request for help waiting for the person, ``(request, context)`` (None: none waits).
        self.assistance: tuple[dict[str, Any], dict[str, Any]] | None = None

    # ------------------------------------------------------------------ layout

    def compose(self) -> ComposeResult:
        yield Header(icon="⚗")
        yield TrialView(id="trial-view")
        yield StatusBar(id="status")
        yield KeyFooter()

    def on_mount(self) -> None:
        self.query_one(CameraView).display = self.camera_visible
        if self.plot_refresh_s > 0:
            self.set_interval(self.plot_refresh_s, self._draw_series)
        if self.view_refresh_s > 0:
            self.set_interval(self.view_refresh_s, self._flush_view)
        if self.spec is not None:
            self.start_trial(self.spec, self.speed)
        self._status()

    @property
    def view(self) -> TrialView:
        return self.query_one(TrialView)

    # ------------------------------------------------------------------ starting and running trials

    def start_trial(self, spec: Any, speed: float | None) -> None:
        """Start ``spec`` now, or as soon as the running trial has stopped."""
        if self.live is not None and not self.live.finished:
            self._next = NewTrial(spec, speed)
            self.live.stop()
            self.view.log.note("stopping the running trial to start the new one")
            return
        if self.live is not None:
            self.view.clear()
        self.spec, self.speed = spec, speed
        self.model, self.error, self._series, self._changed = TrialModel(), None, None, set()
        self.memory_ops, self.assistance = {}, None
        post, token = self.post_message, id(spec)

        def sink(record: Any) -> None:
            # Called from the trial's thread; post_message is thread-safe.
            message = message_for(record)
            message.trial_token = token  # type: ignore[attr-defined]
            post(message)

        self.live = self.trials.open(spec, self.approval, speed, sink, rules=self.rules)
        self.live.trial_token = token  # type: ignore[attr-defined]
        self._show_rules()
        self.post_message(TrialStarted(spec))
        if self.trials.inline:
            self.live.run()
        else:
            self._run_worker(self.live)
        self._status()

    @property
    def session(self) -> Any:
        """The Session trials of this process run on (None while the lab runs in its own process)."""
        return self.trials.session

    @work(thread=True, exclusive=True, exit_on_error=False, group="trial", description="run the trial")
    def _run_worker(self, live: TrialHandle) -> None:
        live.run()

    def _current(self, message: Any) -> bool:
        """Messages of a trial that was replaced are dropped."""
        token = getattr(message, "trial_token", None)
        return token is None or (self.live is not None and token == getattr(self.live, "trial_token", None))

    # ------------------------------------------------------------------ messages from the trial

    def on_lab_event(self, message: LabEvent) -> None:
        if not self._current(message):
            return
        e = message.event
        self._changed |= self.model.apply(e)
        if e["type"] == "decision" and self.query_one(ProposalPane).pending is not None:
            self.query_one(ProposalPane).set_pending(None)
        if e["type"] == "trial.start":
            self.sub_title = e["data"].get("goal_text", "")
        if e["type"] == "memory":
            op = str(e["data"].get("op"))
            self.memory_ops[op] = self.memory_ops.get(op, 0) + 1
        if self.view_refresh_s <= 0 and not self._flush_queued:
            # Drawn once the events already queued behind this one are folded in: a script
            # posts all its events at once, and a draw after each cost a layout pass per event.
            self._flush_queued = True
            self.call_later(self._flush_queued_view)

    def _flush_queued_view(self) -> None:
        self._flush_queued = False
        self._flush_view()

    def _flush_view(self) -> None:
        """Draw what changed since the last flush.

        A trial at 100x sends dozens of events a second; drawing each one would keep the UI
        thread busy (and every log line or tree rebuild costs a layout pass). Folding them into
        the model as they come and drawing at most ``view_refresh_s`` apart keeps the screen
        current and leaves the UI thread free for keys.
        """
        if self._changed:
            changed, self._changed = self._changed, set()
            self.view.update_parts(self.model, changed)
            self._status()

    def on_sensors_updated(self, message: SensorsUpdated) -> None:
        if not self._current(message):
            return
        self._series, self._series_dirty = message.snapshot, True
        if self.plot_refresh_s <= 0:
            self._draw_series()

    def _draw_series(self) -> None:
        # Plotting is the costly part of an update: at most once per plot_refresh_s.
        if self._series_dirty and self._series is not None:
            self._series_dirty = False
            from labconsole.app.widgets.sensor_plots import SensorPlots

            self.query_one(SensorPlots).show(self._series)

    def on_camera_frame(self, message: CameraFrame) -> None:
        if self._current(message):
            self.view.show_camera(message.rgb, message.t_lab)

    def on_approval_requested(self, message: ApprovalRequested) -> None:
        if not self._current(message):
            return
        self._flush_view()  # the proposal it belongs to must be on screen with it
        self.query_one(ProposalPane).set_pending(message.action, str(message.context.get("routed_by", "")))
        self.refresh_bindings()
        self._status()
        self.app.bell()

    # ------------------------------------------------------------------ requests for help

    def on_assistance_requested(self, message: AssistanceRequested) -> None:
        if not self._current(message):
            return
        self._flush_view()
        self.assistance = (message.request, message.context)
        self.view.log.note(f"the agent asks for your help: {job_text(message.request)}; the trial waits for Done or Cannot (h)", "warning", self.model.t_lab)
        self.refresh_bindings()
        self._status()
        self.app.bell()
        self.action_answer_help()

    def action_answer_help(self) -> None:
        """Open the help dialog on the waiting request (again, after Esc closed it)."""
        if self.assistance is None or isinstance(self.app.screen, AssistanceModal):
            return
        request, context = self.assistance

        def done(answer: HelpAnswer | None) -> None:
            if answer is None:
                if self.assistance is not None:
                    self.notify("the request for help still waits: h answers it")
                return
            self._answer_help(answer)

        self.app.push_screen(AssistanceModal(request, context), done)

    def _answer_help(self, answer: HelpAnswer) -> None:
        if self.live is None or self.assistance is None:
            return
        self.live.answer_assistance(answer.done, answer.note)
        self.assistance = None
        self.post_message(AssistanceAnswered(answer.done, answer.note))
        self.refresh_bindings()
        self._status()

    def _drop_help_request(self) -> None:
        """The trial ended or stopped: its request for help no longer waits (the dialog closes)."""
        self.assistance = None
        if isinstance(self.app.screen, AssistanceModal):
            self.app.screen.dismiss(None)

    def on_preview_ready(self, message: PreviewReady) -> None:
        pane = self.query_one(ProposalPane)
        if self._current(message) and pane.pending is not None and action_hash(pane.pending) == message.action_hash:
            pane.set_prediction(message.prediction)
        elif isinstance(self.app.screen, EditModal) and self.app.screen.preview_hash == message.action_hash:
            self.app.screen.show_prediction(message.prediction)  # the preview of an edit, in its dialog

    def preview_edit(self, action: dict[str, Any]) -> bool | None:
        """Preview an edited action (the edit dialog's F5) while its proposal waits; None if it cannot."""
        if self.pending is None or self.live is None or not self.live.can_preview:
            return None
        holding = ((self.model.state or {}).get("A") or {}).get("holding")
        self._preview_worker(self.live, action, holding)
        return True

    def on_trial_finished(self, message: TrialFinished) -> None:
        if not self._current(message):
            return
        self._flush_view()
        self.query_one(ProposalPane).set_pending(None)
        self._drop_help_request()
        self.error = message.error
        if message.error:
            self.view.log.note(f"the trial stopped with an error:\n{message.error}", "error", self.model.t_lab)
        else:
            r = message.result or {}
            self.model.result = r
            verdict = "SUCCESS" if r.get("success") else "goal not reached"
            kept = f" Recorded to {r['recording']}: o writes its report." if r.get("recording") else " Not recorded (--no-record)."
            self.view.log.note(f"trial finished: {verdict}; {r.get('report') or ''}{kept} Press n for a new trial, q to quit.",
                               "success" if r.get("success") else "warning", self.model.t_lab)
            if self.memory_ops:
                from labconsole.bank_changes import OPS

                ops = ", ".join(f"{self.memory_ops[op]} {op}" for op in OPS if op in self.memory_ops)
                self.view.log.note(f"the bank {memory_label(self.spec.memory)} changed: {ops}; ctrl+z undoes this trial's changes", "warning", self.model.t_lab)
        self.refresh_bindings()
        self._status()
        if self._next is not None:
            nxt, self._next = self._next, None
            self.start_trial(nxt.spec, nxt.speed)

    # ------------------------------------------------------------------ status

    def trial_state(self) -> str:
        return trial_state(self.live, error=self.error, ended=self.model.result is not None, waiting=self.query_one(ProposalPane).pending is not None or self.assistance is not None)

    def _status(self) -> None:
        s = self.spec
        if s is None:
            self.query_one(StatusBar).show([("", "no trial: press n to start one")])
            return
        mode = self.live.mode if self.live else self.approval
        goal = (self.model.start or {}).get("goal") or s.goal.to_dict()
        progress = progress_text(goal, self.model.state)
        fields = [("task", s.goal.task), ("", s.goal.text()), *([("now", progress)] if progress else []), ("method", s.method), ("policy", s.policy),
                  ("seed", s.seed), ("lab time", f"{self.model.t_lab:.1f} s"), ("step", self.model.step),
                  ("speed", speed_label(self.live.speed if self.live else self.speed)), ("approval", mode), ("memory", memory_label(s.memory)),
                  ("rec", record_label(getattr(s, "record", None), (self.model.result or {}).get("recording")))]
        if s.policy == "llm" or self.model.llm_requests:
            fields.insert(next(i for i, (k, _) in enumerate(fields) if k == "policy") + 1,
                          ("tokens", f"{self.model.llm_tokens} ({self.model.llm_requests} requests)"))
        self.state_text = self.trial_state()
        ended = self.live is not None and (self.error is not None or self.model.result is not None)
        outcome = outcome_text(self.model.result, (self.model.start or {}).get("goal"), error=self.error, stopped=self.live.stop_requested) if ended else ""
        self.query_one(StatusBar).show(fields, self.state_text, outcome)

    # ------------------------------------------------------------------ approval

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action in _NEEDS_PENDING:
            return self.live is not None and self.query_one(ProposalPane).pending is not None
        if action == "answer_help":
            return self.live is not None and self.assistance is not None
        if action in ("toggle_pause", "stop"):
            return self.live is not None and not self.live.finished
        if action == "report":
            return bool((self.model.result or {}).get("recording"))
        if action == "undo_memory":
            return self.model.result is not None and bool(self.memory_ops) and getattr(self.spec, "memory", None) is not None
        return True

    @property
    def pending(self) -> dict[str, Any] | None:
        return self.query_one(ProposalPane).pending

    def _resolve(self, kind: str, action: dict[str, Any] | None = None, reason: str = "") -> None:
        pending = self.pending
        if self.live is None or pending is None:
            return
        self.live.resolve(kind, action=action, reason=reason)
        self.query_one(ProposalPane).set_pending(None)
        self.post_message(ApprovalResolved(kind, action or pending, reason))
        self.refresh_bindings()
        self._status()

    def action_approve(self) -> None:
        self._resolve("approve")

    def action_veto(self) -> None:
        def done(reason: str | None) -> None:
            if reason is not None:
                self._resolve("veto", reason=reason)

        self.app.push_screen(VetoModal(self.pending), done)

    def action_edit(self) -> None:
        if self.pending is None:
            return

        def done(action: dict[str, Any] | None) -> None:
            if action is not None:
                self._resolve("edit", action=action)

        self.app.push_screen(EditModal(self.pending), done)

    def action_like(self) -> None:
        pending = self.pending
        if pending is None or self.live is None:
            return
        rules = self.live.rules
        suggestion = suggest_rule(pending, rules, next(self._like_ids))

        def done(edit: RuleEdit | None) -> None:
            if edit is None or edit.rule is None:
                return
            self._apply_rule_edit(edit)
            self.notify(f"rule {edit.rule.id}: {edit.rule.describe()}", title="approval rule added")
            self._resolve("approve")

        self.app.push_screen(RuleEditor(suggestion, new=True, title="Approve actions like this"), done)

    def action_new_rule(self) -> None:
        if self.live is None:
            return
        rule = ApprovalRule(id=f"rule-{next(self._like_ids)}", effect="ask", action="pour")
        self.app.push_screen(RuleEditor(rule, new=True), lambda edit: edit is not None and self._apply_rule_edit(edit))

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        if not isinstance(event.data_table, RulesTable) or self.live is None:
            return
        rule = next((r for r in self.live.rules if r.id == event.row_key.value), None)
        if rule is not None:
            self.app.push_screen(RuleEditor(rule, new=False), lambda edit: edit is not None and self._apply_rule_edit(edit))

    def _apply_rule_edit(self, edit: RuleEdit) -> None:
        assert self.live is not None
        rules = [r for r in self.live.rules if r.id != edit.original_id]
        if edit.rule is not None:
            rules = [r for r in rules if r.id != edit.rule.id]
            # Person-made rules go first in the table; precedence does not depend on order.
            rules.insert(0, edit.rule)
        self.rules = rules
        self.live.set_rules(rules)
        self._show_rules()

    def _show_rules(self) -> None:
        if self.live is not None:
            self.query_one(RulesTable).show_rules(self.live.rules)

    def action_preview(self) -> None:
        pending = self.pending
        if pending is None or self.live is None:
            return
        if not self.live.can_preview:
            self.notify("preview needs the live lab", severity="warning")
            return
        holding = ((self.model.state or {}).get("A") or {}).get("holding")
        self.query_one(ProposalPane).set_prediction(None, running=True)
        self._preview_worker(self.live, pending, holding)

    @work(thread=True, exclusive=True, exit_on_error=False, group="preview", description="preview the pending action on a copy of the lab")
    def _preview_worker(self, live: TrialHandle, action: dict[str, Any], holding: Any) -> None:
        live.preview(action, holding, action_hash(action))

    def action_cycle_mode(self) -> None:
        if self.live is None:
            return
        mode = MODES[(MODES.index(self.live.mode) + 1) % len(MODES)]
        self.set_mode(mode)

    def set_mode(self, mode: str) -> None:
        """Switch the approval mode of the running trial (and of the next ones)."""
        self.approval = mode
        if self.live is not None:
            self.live.set_mode(mode)
        self.notify(f"approval mode: {mode}" + ("  (the action waiting now still needs you)" if self.pending is not None and mode != "always" else ""))
        self._status()

    def action_toggle_raw(self) -> None:
        pane = self.query_one(ProposalPane)
        pane.set_raw(not pane.show_raw)

    # ------------------------------------------------------------------ trial control

    def action_toggle_pause(self) -> None:
        live = self.live
        if live is None or live.finished:
            return
        if live.paused or live.pause_requested:
            live.resume()
            self.notify("resumed")
        else:
            live.pause()
            self.notify("pausing at the next checkpoint")
        self._status()

    def action_stop(self) -> None:
        if self.live is not None and not self.live.finished:
            self.live.stop()
            self._drop_help_request()  # stopping answers it: cannot, "the trial was stopped"
            self.view.log.note("stop requested: nothing more is dispatched", "warning", self.model.t_lab)
            self._status()

    def action_new_trial(self) -> None:
        def done(answer: NewTrial | None) -> None:
            if answer is not None:
                self.start_trial(answer.spec, answer.speed)

        self.app.push_screen(NewTrialScreen(self.spec, self.live.speed if self.live else self.speed), done)

    def set_speed(self, speed: float | None) -> None:
        self.speed = speed
        if self.live is not None:
            self.live.speed = speed
        self._status()

    def _step_speed(self, direction: int) -> None:
        current = self.live.speed if self.live else self.speed
        i = SPEEDS.index(current) if current in SPEEDS else len(SPEEDS) - 1
        self.set_speed(SPEEDS[max(0, min(len(SPEEDS) - 1, i + direction))])
        self.notify(f"speed {speed_label(self.speed)}")

    def action_faster(self) -> None:
        self._step_speed(+1)

    def action_slower(self) -> None:
        self._step_speed(-1)

    def action_next_pane(self) -> None:
        shown = self.view.next_side()
        self.notify(f"showing {shown}" if shown else "every pane is shown at this width")

    def action_toggle_camera(self) -> None:
        cam = self.query_one(CameraView)
        cam.display = not cam.display
        self.camera_visible = cam.display

    def on_unmount(self) -> None:
        # However the app ends (q, an exception, a test's teardown), the trial's thread must
        # not be left waiting for a person who is gone.
        self.shutdown()

    def shutdown(self) -> None:
        """Stop the trial and let go of the lab and bank (the app is quitting); idempotent."""
        self.trials.shutdown(self.live)
