"""An ALFWorld episode in the console: text state, proposal, gate verdict and retrieved
experience in four panes, and the same approve / veto / edit as for lab trials.

The episode runs in a thread worker; before each dispatch it waits for the person's decision
(`Decision`), which the keys give. `AlfworldApp` opens the screen on its own (``labconsole
alfworld play``); the screen needs nothing of the lab console's run screen.
"""

from __future__ import annotations

import json
import threading
from typing import Any, Callable

from textual import work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Grid
from textual.screen import Screen
from textual.widgets import Footer, Header, Input, Static


class Decision:
    """One pending decision: the worker waits on it; the keys resolve it."""

    def __init__(self, proposal: dict[str, Any]):
        self.proposal = proposal
        self._done = threading.Event()
        self.result: tuple[str, str | None, str] = ("veto", None, "no decision")

    def resolve(self, decision: str, command: str | None, reason: str) -> None:
        self.result = (decision, command, reason)
        self._done.set()

    def wait(self, closed: threading.Event) -> tuple[str, str | None, str]:
        while not self._done.wait(0.1):
            if closed.is_set():  # the screen went away: refuse, so the episode ends on its own
                return ("veto", None, "screen closed")
        return self.result


class AlfworldEpisodeScreen(Screen):
    """Four panes over one household episode, decided step by step by a person."""

    BINDINGS = [
        Binding("a", "approve", "Approve", id="alfworld.approve", tooltip="Dispatch the proposed command"),
        Binding("v", "veto", "Veto", id="alfworld.veto", tooltip="Refuse the command: the step is spent looking around"),
        Binding("e", "edit", "Edit", id="alfworld.edit", tooltip="Type another command; it goes through the gate first"),
        Binding("escape", "close", "Back", id="alfworld.close", tooltip="Leave the episode screen"),
    ]
    DEFAULT_CSS = """
    AlfworldEpisodeScreen Grid { grid-size: 2 2; grid-gutter: 1; }
    AlfworldEpisodeScreen .pane { border: round $accent; padding: 0 1; height: 100%; overflow-y: auto; }
    AlfworldEpisodeScreen Input { dock: bottom; display: none; }
    AlfworldEpisodeScreen Input.editing { display: block; }
    """

    def __init__(self, run_episode: Callable[[Callable[[dict[str, Any]], tuple[str, str | None, str]], Callable[[dict[str, Any]], None]], Any]):
        """`run_episode(approve, subscriber)` plays the episode (in a worker) and returns its result."""
        super().__init__()
        self._run_episode = run_episode
        self.pending: Decision | None = None
        self.result: Any = None
        self.events: list[dict[str, Any]] = []
        self._gone = threading.Event()

    def on_unmount(self) -> None:
        self._gone.set()

    def compose(self) -> ComposeResult:
        yield Header()
        with Grid():
            yield Static("waiting for the game...", id="pane-state", classes="pane")
            yield Static("", id="pane-proposal", classes="pane")
            yield Static("", id="pane-gate", classes="pane")
            yield Static("", id="pane-retrieved", classes="pane")
        # Disabled until an edit starts, so the keys a/v/e reach the screen, not the box.
        yield Input(placeholder="command, e.g. go to countertop 1 (Enter sends, Esc cancels)", id="edit", disabled=True)
        yield Footer()

    def on_mount(self) -> None:
        for pane, title in (("state", "text state"), ("proposal", "proposal"), ("gate", "gate verdict"), ("retrieved", "retrieved experience")):
            self.query_one(f"#pane-{pane}", Static).border_title = title
        self.play()

    @work(thread=True, exclusive=True, exit_on_error=False, group="alfworld", description="ALFWorld episode")
    def play(self) -> None:
        result = self._run_episode(self._approve, self._on_event)
        if not self._gone.is_set():
            self.app.call_from_thread(self._finished, result)

    # ---------------------------------------------------------------- worker side

    def _on_event(self, event: dict[str, Any]) -> None:
        if not self._gone.is_set():
            self.app.call_from_thread(self._show_event, event)

    def _approve(self, proposal: dict[str, Any]) -> tuple[str, str | None, str]:
        if self._gone.is_set():
            return ("veto", None, "screen closed")
        decision = Decision(proposal)
        self.app.call_from_thread(self._ask, decision)
        return decision.wait(self._gone)

    # ---------------------------------------------------------------- UI side

    def _ask(self, decision: Decision) -> None:
        self.pending = decision
        p = decision.proposal
        self.query_one("#pane-proposal", Static).update(f"{p['intent']}\n\n> {p['command']}\n\n[a] approve  [v] veto  [e] edit")
        v = p["verdict"]
        verdict = "allowed" if v["allowed"] else f"BLOCKED {v['layer']} {v['code']}: {v['message']}\nremedy: {v['remedy']}"
        self.query_one("#pane-gate", Static).update(verdict)
        lines = [f"[{h['kind']}] {h['text']}  ({h['score']:.2f})" for h in p.get("retrieved", [])]
        self.query_one("#pane-retrieved", Static).update("\n".join(lines) or "(no experience retrieved)")

    def _show_event(self, event: dict[str, Any]) -> None:
        self.events.append(event)
        t, d = event["type"], event["data"]
        if t == "trial.start":
            self.sub_title = d["goal_text"]
            self.query_one("#pane-state", Static).update(d["observation"])
        elif t == "state":
            self._state = d
        elif t == "dispatch":
            s = getattr(self, "_state", {})
            held = ", ".join(d.get("inventory") or []) or "nothing"
            self.query_one("#pane-state", Static).update(
                f"step {event['step']}: > {d['command']}\n{d['observation']}\n\nat {s.get('location')}  holding {held}\n"
                f"seen: {json.dumps(s.get('seen', {}))}")
        elif t == "gate" and not d["allowed"]:
            self.query_one("#pane-gate", Static).update(f"BLOCKED {d['layer']} {d['code']}: {d['message']}\nremedy: {d['remedy']}")

    def _finished(self, result: Any) -> None:
        self.result = result
        won = getattr(result, "won", False)
        self.query_one("#pane-proposal", Static).update(f"episode over: {'WON' if won else 'not won'} in {getattr(result, 'steps', '?')} steps")

    def _decide(self, decision: str, command: str | None, reason: str) -> None:
        if self.pending is None:
            return
        pending, self.pending = self.pending, None
        pending.resolve(decision, command, reason)

    def action_approve(self) -> None:
        self._decide("approve", None, "approved by a person")

    def action_veto(self) -> None:
        self._decide("veto", None, "vetoed by a person")

    def action_edit(self) -> None:
        if self.pending is None:
            return
        box = self.query_one("#edit", Input)
        box.value = self.pending.proposal["command"]
        box.disabled = False
        box.add_class("editing")
        box.focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.input.remove_class("editing")
        event.input.disabled = True
        self._decide("edit", event.value.strip(), "edited by a person")

    def action_close(self) -> None:
        box = self.query_one("#edit", Input)
        if box.has_class("editing"):
            box.remove_class("editing")
            box.disabled = True
            return
        if self.pending is not None:
            self._decide("veto", None, "screen closed")
        self.app.exit(self.result)


class AlfworldApp(App):
    """The episode screen as its own app (``labconsole alfworld play``)."""

    TITLE = "LabEvolver - ALFWorld"

    def __init__(self, run_episode: Callable[..., Any]):
        super().__init__()
        self._run_episode = run_episode

    def on_mount(self) -> None:
        self.push_screen(AlfworldEpisodeScreen(self._run_episode))
