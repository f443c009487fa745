"""End to end: the real ``labconsole`` program in a real terminal (tmux), driven by keys.

Starts ``labconsole run --seed 1 --approval always`` in a 200x50 tmux window, waits for text,
sends keys and reads the screen back with ``capture-pane``: approve (the Lab state shows what
the approved action changed), veto with a reason, edit (re-gated, then dispatched), quit.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed (bash scripts/bootstrap.sh test installs it)")

LABCONSOLE = Path(sys.executable).with_name("labconsole")
#: The checkout under test: the program must load this code, whatever the venv was installed from.
REPO = Path(__file__).resolve().parents[2]


class Terminal:
    """One tmux session running one command."""

    def __init__(self, command: str, env: dict[str, str], width: int = 200, height: int = 50) -> None:
        self.name = f"labconsole-e2e-{uuid.uuid4().hex[:8]}"
        args = ["tmux", "new-session", "-d", "-s", self.name, "-x", str(width), "-y", str(height)]
        for k, v in env.items():
            args += ["-e", f"{k}={v}"]
        # COLUMNS/LINES would override the pane's real size (a tmux server started from a test
        # runner may carry them in its global environment): drop them for the program.
        clean = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
        # After the program the pane says how it ended, and stays a while to be read.
        subprocess.run([*args, f"env -u COLUMNS -u LINES {command}; echo; echo \"EXIT=$?\"; sleep 60"], check=True, env=clean)

    def screen(self) -> str:
        return subprocess.run(["tmux", "capture-pane", "-p", "-t", self.name], capture_output=True, text=True, check=True).stdout

    def keys(self, *keys: str, literal: bool = False) -> None:
        subprocess.run(["tmux", "send-keys", "-t", self.name, *(["-l"] if literal else []), *keys], check=True)

    def wait_for(self, pattern: str, timeout: float = 30.0, after: str | None = None) -> str:
        """Poll the screen until ``pattern`` (a regex) shows; returns the screen."""
        deadline = time.monotonic() + timeout
        screen = ""
        while time.monotonic() < deadline:
            screen = self.screen()
            if re.search(pattern, screen):
                return screen
            time.sleep(0.1)
        raise AssertionError(f"{pattern!r} did not show within {timeout} s; the screen was:\n{screen}")

    def exit_status(self) -> str | None:
        """The program's exit status once it has ended, else None."""
        m = re.search(r"^EXIT=(\d+)$", self.screen(), re.M)
        return m.group(1) if m else None

    def close(self) -> None:
        subprocess.run(["tmux", "kill-session", "-t", self.name], capture_output=True)


def _step_of(screen: str) -> int:
    m = re.search(r"step (\d+)  intent", screen)
    assert m, screen
    return int(m.group(1))


def _pending_action(screen: str) -> str:
    m = re.search(r"│action (\w+)\s", screen)
    assert m, screen
    return m.group(1)


@pytest.fixture
def terminal(tmp_path):
    env = {
        "LABCONSOLE_CONFIG": str(tmp_path / "absent.toml"),
        "LABCONSOLE_KEYMAP": str(tmp_path / "absent-keymap.toml"),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "TERM": "xterm-256color",
        "PYTHONPATH": str(REPO),
        # The console records every trial into the data folder: a test's, not the user's.
        "XDG_DATA_HOME": str(tmp_path / "data"),
    }
    term = Terminal(f"{LABCONSOLE} run --seed 1 --approval always --max-steps 20", env)
    yield term
    term.close()


def test_approve_veto_edit_and_quit_in_a_real_terminal(terminal):
    t = terminal
    # The Proposal pane and the status bar are drawn in separate refreshes: wait for both (a
    # clean clone's CI once caught the screen between the two).
    screen = t.wait_for(r"(?s)(?=.*AWAITING APPROVAL)(?=.*WAITING FOR YOU)", timeout=60)
    for title in ("Lab state", "Proposal", "Gate", "Experience"):
        assert f"─ {title} ─" in screen
    assert "WAITING FOR YOU" in screen and "approval always" in screen
    assert re.search(r"holding: None", screen)

    # approve: the action is dispatched and the Lab state shows what it changed
    step, action = _step_of(screen), _pending_action(screen)
    obj = re.search(r'object = "(\w+)"', screen)
    t.keys("a")
    screen = t.wait_for(rf"dispatch {action} ")
    assert re.search(rf"{step:3d} APPROVE by human", screen)
    if action == "grasp" and obj and "-> ok" in screen:
        screen = t.wait_for(rf"holding: {obj.group(1)}")
        assert not re.search(r"holding: None", screen)

    # veto, with a reason
    screen = t.wait_for(rf"AWAITING APPROVAL[\s\S]*step (?!{step}\b)\d+  intent")
    step = _step_of(screen)
    t.keys("v")
    t.wait_for(r"Veto: why\?")
    t.keys("tool is not clean", literal=True)
    t.keys("Enter")
    screen = t.wait_for(r"VETO by human: tool is not clean")
    assert re.search(rf"{step:3d} VETO by human", screen)

    # edit: replace the action; the gate checks the edit, then it runs
    screen = t.wait_for(rf"AWAITING APPROVAL[\s\S]*step (?!{step}\b)\d+  intent")
    step = _step_of(screen)
    t.keys("e")
    t.wait_for(r"Edit the action")
    edited = '{"action": "wait", "args": {"duration_s": 3}}'
    for _ in range(3):
        # F7 selects all, typing replaces the selection. Textual runs a key binding only after
        # the key has bubbled back up from the editor, so characters sent in the same instant
        # reach the editor first: give F7 a moment, check the editor holds just the edit, and
        # else select and type again.
        t.keys("F7")
        time.sleep(0.5)
        t.keys(edited, literal=True)
        time.sleep(0.3)
        screen = t.screen()
        if f"▊ {edited} " in screen and not re.search(r'▊ +"action": "', screen):
            break
    t.keys("C-s")
    screen = t.wait_for(r"EDIT by human[\s\S]*edit re-gated: PASS")
    screen = t.wait_for(r"dispatch wait 3 s -> ok")

    # quit
    t.keys("q")
    deadline = time.monotonic() + 20
    while t.exit_status() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert t.exit_status() == "0", t.screen()


@pytest.mark.parametrize("size", [(80, 24), (100, 30)], ids=["80x24", "100x30"])
def test_a_small_terminal_shows_the_preview_the_dialogs_error_and_keeps_the_trial(tmp_path, size):
    """The real program at 80x24 and 100x30: the preview comes into view, the New-trial dialog
    says what is wrong beside its buttons, the status bar says where the trial is recorded, and
    the trial's recording is there after quitting."""
    data = tmp_path / "data"
    env = {"LABCONSOLE_CONFIG": str(tmp_path / "absent.toml"), "LABCONSOLE_KEYMAP": str(tmp_path / "absent-keymap.toml"),
           "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "TERM": "xterm-256color", "PYTHONPATH": str(REPO), "XDG_DATA_HOME": str(data)}
    t = Terminal(f"{LABCONSOLE} run --seed 1 --approval always --max-steps 20", env, width=size[0], height=size[1])
    try:
        # The Proposal pane and the status bar are redrawn apart: a frame can show the one
        # before the other (CI once caught "AWAITING APPROVAL" beside a status bar at step 0).
        screen = t.wait_for(r"(?s)(?=.*AWAITING APPROVAL)(?=.*(?:WAITING FOR YOU|rec ))", timeout=90)
        assert "rec " in screen.splitlines()[-2] or "WAITING FOR YOU" in screen
        t.keys("p")
        t.wait_for(r"predicted on a copy of the lab", timeout=60)
        t.keys("n")
        t.wait_for(r"New trial: ctrl\+s starts it")
        # Its plan (worked out in a process of its own) is there: the dialog is mounted, its
        # first field focused, and keys land where they are typed.
        t.wait_for(r"bench \(inventory|no plan", timeout=60)
        t.keys("Tab")
        time.sleep(0.5)
        t.keys("BSpace", "BSpace", "BSpace", "BSpace")
        time.sleep(0.5)
        t.keys("15", literal=True)
        t.wait_for(r"target pH +15 ")
        t.keys("C-s")
        screen = t.wait_for(r"Not started: target pH 15\.0 is not a pH")
        assert "Start" in screen and "Cancel" in screen
        t.keys("Escape")
        t.wait_for(r"WAITING FOR YOU")  # the Proposal pane stays scrolled to the preview asked for
        t.keys("q")
        deadline = time.monotonic() + 30
        while t.exit_status() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        screen = t.screen()
        assert t.exit_status() == "0", screen
        assert "trials recorded to" in " ".join(screen.split()), screen
    finally:
        t.close()
    assert list((data / "labconsole" / "recordings").glob("*.mcap")), "the console trial was not kept"
