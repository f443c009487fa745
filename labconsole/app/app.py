"""The Textual lab console: run, memory and replay screens over one embedded lab."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Iterable

from textual.app import App, SystemCommand
from textual.binding import Binding
from textual.screen import Screen

from labconsole.app.commands import ConsoleCommands, take_screenshot
from labconsole.app.screens.assistance import AssistanceModal
from labconsole.app.screens.confirm import ConfirmScreen
from labconsole.app.screens.dialog import Dialog
from labconsole.app.screens.edit import EditModal
from labconsole.app.screens.help import HelpScreen
from labconsole.app.screens.memory import MemoryScreen
from labconsole.app.screens.new_trial import NewTrialScreen
from labconsole.app.screens.open_recording import OpenRecordingScreen
from labconsole.app.screens.replay import ReplayScreen
from labconsole.app.screens.rule_editor import RuleEditor
from labconsole.app.screens.run import RunScreen
from labconsole.app.screens.veto import VetoModal
from labconsole.app.settings import ConsoleSettings, load_settings
from labconsole.app.themes import THEMES
from labconsole.app.widgets.key_footer import COMPACT_WIDTH, NARROW_WIDTH, SHORT_HEIGHT
from labconsole.app.widgets.status_bar import StatusBar


class LabConsoleApp(App):
    """Run trials of the embedded lab with a person in the loop, query what the agent learned,
    and replay recordings.

    Args:
        spec: The trial to start with (:class:`labconsole.session.RunSpec`); None for none.
        approval: Approval mode, ``always``, ``risky`` or ``never``.
        speed: Lab seconds per wall second; None for as fast as possible (default from settings).
        session: A :class:`labconsole.session.Session` to run on (tests); else the console makes one.
        settings: Console settings (default: :func:`load_settings`).
        replay: Open this MCAP recording instead of running a trial.
        memory: Experience bank file for the Memory screen when no trial holds one open.
        script: Events to show instead of running the lab (snapshot tests, demos).
        script_pending: ``(action, context)`` left awaiting approval after ``script``.
        approval_rules: The approval rules to start with (default: agents.safety.approval.DEFAULT_RULES).
        cursor_blink: False makes every text cursor steady (snapshot tests).
        show_timings: False leaves wall-clock timings off the screen (snapshot tests).
        scratch: The :class:`labconsole.scratch_bank.ScratchBank` the trials learn in; at quit
            the person chooses to merge it into the real bank, drop it or keep its file.
    """

    TITLE = "LabEvolver lab console"
    CSS_PATH = ["global.tcss", "app.tcss"]
    # Every screen gets one class by width and one by height (the layouts of app.tcss): below
    # NARROW_WIDTH columns -narrow, below COMPACT_WIDTH -compact, else -wide; below SHORT_HEIGHT
    # rows -short.
    HORIZONTAL_BREAKPOINTS = [(0, "-narrow"), (NARROW_WIDTH, "-compact"), (COMPACT_WIDTH, "-wide")]
    VERTICAL_BREAKPOINTS = [(0, "-short"), (SHORT_HEIGHT, "-tall")]
    COMMANDS = App.COMMANDS | {ConsoleCommands}
    BINDINGS = [
        Binding("q", "quit", "Quit", id="app.quit", tooltip="Stop the trial and leave the console"),
        Binding("f1,question_mark", "help", "Help", id="app.help", tooltip="Every key, its binding id and what it does"),
        Binding("f2", "memory", "Memory", id="app.memory", tooltip="SQL over the experience bank: example queries, a record and its history"),
        Binding("f3", "replay", "Replay", id="app.replay", tooltip="Pick a recent recording (or type a path) and step through it"),
        Binding("f4", "next_theme", "Theme", id="app.theme", tooltip="Next colour theme", show=False),
    ]

    def __init__(self, spec: Any = None, approval: str = "risky", speed: float | None = None, *, session: Any = None,
                 settings: ConsoleSettings | None = None, replay: str | Path | None = None, memory: str | None = None,
                 script: list[dict[str, Any]] | None = None, script_pending: tuple[dict[str, Any], dict[str, Any]] | None = None,
                 approval_rules: list[Any] | None = None, cursor_blink: bool = True, show_timings: bool = True, scratch: Any = None) -> None:
        super().__init__()
        self.settings = settings if settings is not None else load_settings()
        self.spec, self.approval = spec, approval
        self.speed = speed if speed is not None else self.settings.speed_value
        self.session = session
        self.replay_path = Path(replay) if replay is not None else None
        self.memory_path = memory or getattr(spec, "memory", None)
        self.script, self.script_pending = script, script_pending
        self.approval_rules = approval_rules
        self.cursor_blink = cursor_blink
        self.show_timings = show_timings
        self.keymap = dict(self.settings.keymap)
        self._memory_bank: Any = None
        self.notices: list[str] = []  # every notice shown, in order (tests read it)
        #: The session's scratch bank (``run --scratch``) and, once asked at quit, what to do with it.
        self.scratch, self.scratch_decision = scratch, None
        for theme in THEMES:
            self.register_theme(theme)
        self.theme = self.settings.theme if self.settings.theme in self.available_themes else "labevolver"
        if self.keymap:
            self.set_keymap(self.keymap)

    def notify(self, message: str, *, title: str = "", severity: Any = "information", timeout: float | None = None, markup: bool = True) -> None:
        """A notice where the person looks, covering nothing: in the open dialog's foot, else in
        the screen's status bar; a toast (at the top) only on a screen with neither."""
        if threading.get_ident() != self._thread_id:
            self.call_from_thread(self.notify, message, title=title, severity=severity, timeout=timeout, markup=markup)
            return
        text = f"{title}: {message}" if title else message
        self.notices.append(text)
        screen = self.screen
        if isinstance(screen, Dialog) and screen.show_notice(text):
            return
        bars = screen.query(StatusBar)
        if bars:
            bars.first(StatusBar).note(text, str(severity), timeout)
            return
        super().notify(message, title=title, severity=severity, timeout=timeout, markup=markup)

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        # Textual's Screenshot saves into ~/Downloads and says nothing when that folder is
        # missing: ours says where it saved, or why it could not.
        for command in super().get_system_commands(screen):
            if command.title != "Screenshot":
                yield command
        yield SystemCommand("Screenshot", "Save an SVG screenshot of the screen (~/Downloads, else this folder) and say where",
                            lambda: self.set_timer(0.1, lambda: take_screenshot(self)))

    def get_default_screen(self) -> Screen:
        if self.replay_path is not None:
            return ReplayScreen(self.replay_path, closable=False)
        return RunScreen(self.spec, self.approval, self.speed, session=self.session, script=self.script, script_pending=self.script_pending,
                         plot_refresh_s=self.settings.plot_refresh_s, view_refresh_s=self.settings.view_refresh_s, camera=self.settings.camera, rules=self.approval_rules,
                         lab_process=self.settings.lab_process)

    @classmethod
    def binding_sources(cls) -> list[tuple[str, type]]:
        """(scope, class) for each class that declares key bindings (help screen, docs, tests)."""
        return [
            ("everywhere", cls), ("run", RunScreen), ("memory", MemoryScreen), ("replay", ReplayScreen),
            ("veto", VetoModal), ("help request", AssistanceModal), ("edit", EditModal), ("rule", RuleEditor), ("new trial", NewTrialScreen),
            ("open recording", OpenRecordingScreen), ("confirm", ConfirmScreen), ("help", HelpScreen),
        ]

    @property
    def run_screen(self) -> RunScreen | None:
        for screen in self.screen_stack:
            if isinstance(screen, RunScreen):
                return screen
        return None

    # ------------------------------------------------------------------ app-wide actions

    def action_help(self) -> None:
        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen())

    def action_memory(self) -> None:
        if isinstance(self.screen, MemoryScreen):
            self.pop_screen()
        else:
            self.push_screen(MemoryScreen(self.bank))

    def action_replay(self) -> None:
        from labconsole.data_folder import default_recordings_folder, recent_recordings

        def done(path: Path | None) -> None:
            if path is not None:
                self.push_screen(ReplayScreen(path))

        run = self.run_screen
        folders = [f for f in (getattr(getattr(run, "spec", None), "record", None), self.replay_path, default_recordings_folder()) if f]
        self.push_screen(OpenRecordingScreen(str(self.replay_path or ""), recent_recordings(folders)), done)

    def action_next_theme(self) -> None:
        names = sorted(self.available_themes)
        self.theme = names[(names.index(self.theme) + 1) % len(names)] if self.theme in names else names[0]

    def _ask_about_scratch(self) -> None:
        from labconsole.app.screens.confirm import ConfirmScreen

        s = self.scratch
        summary = s.summary()
        added = "".join(f"\n  + {t}" for t in summary.added[:20])
        body = (f"This session's trials learned in a scratch copy of {s.original}:\n  {summary.text()}{added}\n\n"
                f"Merge makes the copy the bank (only if nothing else changed {s.original.name} meanwhile); drop deletes the copy; "
                f"keep leaves it at {s.path} and the bank as it was.")

        def done(answer: str | None) -> None:
            if answer is not None:
                self.scratch_decision = answer
                self.call_later(self.action_quit)

        self.push_screen(ConfirmScreen("Scratch bank: merge what this session learned?", body,
                                       [("merge", "Merge into the bank", "warning"), ("drop", "Drop it", "error"), ("keep", "Keep the copy", "default")]), done)

    def bank(self) -> Any:
        """The experience bank for the Memory screen: the one the trials write to, else the
        ``--memory`` file opened read-only. Raises BankError saying how to give one."""
        from memory import BankError, ExperienceBank

        run = self.run_screen
        bank = run.trials.bank(run.spec) if run is not None else None
        if bank is not None:
            return bank
        if self._memory_bank is None:
            if not self.memory_path:
                raise BankError("no experience bank: start the console with --memory PATH (or set $LABCONSOLE_MEMORY)")
            if not Path(self.memory_path).exists():
                raise BankError(f"{self.memory_path}: no bank there yet; it is created by the first trial that uses it")
            self._memory_bank = ExperienceBank(self.memory_path, read_only=True)
        return self._memory_bank

    async def action_quit(self) -> None:
        if self.scratch is not None and self.scratch_decision is None:
            self._ask_about_scratch()
            return
        run = self.run_screen
        result = None
        if run is not None:
            result = run.model.result
            run.shutdown()
        if self._memory_bank is not None:
            self._memory_bank.close()
        self.exit(result)

