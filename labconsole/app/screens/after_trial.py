"""What the run screen offers once a trial has ended: its report (``o``) and the undo of what it
changed in the bank (``ctrl+z``, after a confirmation that lists the changes)."""

from __future__ import annotations

from typing import Any

from textual import work

from labconsole.event_text import memory_label


class AfterTrialActions:
    """Mixed into :class:`labconsole.app.screens.run.RunScreen` (which has ``model``, ``spec``,
    ``view`` and ``memory_ops``); the work runs in thread workers and reports by notices."""

    model: Any
    spec: Any
    view: Any
    memory_ops: dict[str, int]
    app: Any
    notify: Any
    refresh_bindings: Any

    def action_undo_memory(self) -> None:
        trial_id = (self.model.result or {}).get("trial_id")
        if trial_id:
            self._undo_worker(str(trial_id), confirmed=False)

    @work(thread=True, exclusive=True, exit_on_error=False, group="undo", description="undo a trial's memory changes")
    def _undo_worker(self, trial_id: str, confirmed: bool) -> None:
        from labconsole.bank_changes import trial_changes, undo_trial

        try:
            bank = self.app.bank()  # type: ignore[attr-defined]
            if not confirmed:
                changes = trial_changes(bank, trial_id)
                self.app.call_from_thread(self._confirm_undo, trial_id, changes)
                return
            undone = undo_trial(bank, trial_id)
            self.app.call_from_thread(self._undone, trial_id, undone)
        except Exception as exc:  # no bank, a lock, a rollback refused: say so, change nothing more
            self.app.notify(f"could not undo the memory changes of {trial_id}: {exc}", severity="error")

    def _confirm_undo(self, trial_id: str, changes: Any) -> None:
        from labconsole.app.screens.confirm import ConfirmScreen

        if not changes.events:
            self.notify(f"{trial_id} left nothing in the bank to undo")
            return
        lines = [f"  {e.op:<9} {e.experience_id}  {e.delta:+.2f}  {e.reason}" for e in changes.events]
        body = (f"Trial {trial_id} changed the bank {memory_label(self.spec.memory)}: {changes.summary()}.\n"
                "Undo rolls each change back, newest first (the bank keeps the history, ROLLBACK events included):\n\n" + "\n".join(lines))
        self.app.push_screen(ConfirmScreen("Undo what this trial changed in the bank?", body, [("undo", "Undo the changes", "warning"), ("keep", "Keep them", "default")]),
                             lambda answer: answer == "undo" and self._undo_worker(trial_id, confirmed=True))

    def _undone(self, trial_id: str, undone: Any) -> None:
        self.memory_ops = {}
        self.view.log.note(f"undid {undone.summary()} of {trial_id} in the bank", "warning", self.model.t_lab)
        self.notify(f"undone: {undone.summary()}")
        self.refresh_bindings()

    def action_report(self) -> None:
        recording = (self.model.result or {}).get("recording")
        if not recording:
            self.notify("this trial was not recorded: nothing to report from", severity="warning")
            return
        self.notify("writing the report...")
        self._report_worker(str(recording))

    @work(thread=True, exclusive=True, exit_on_error=False, group="report", description="write the trial's report")
    def _report_worker(self, recording: str) -> None:
        from pathlib import Path

        from labconsole.trial_report import write_report

        out = Path(recording).with_name(Path(recording).stem + "-report")
        try:
            written = write_report(recording, out)
            self.app.notify(f"report written: {written.folder / 'report.md'}")
        except Exception as exc:  # a damaged recording or a full disk: say so, keep the console
            self.app.notify(f"could not write the report: {exc}", severity="error")
