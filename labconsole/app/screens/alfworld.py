"""An ALFWorld episode in the console: text state, proposal, gate verdict and retrieved
experience in four panes, and the same approve / veto / edit as for lab trials.

The episode runs in a thread worker; before each command is played it asks the console's
approver (``agents.safety.approval.InteractiveApprover``, every command asked), which waits for
the person's decision; the keys give it. `AlfworldApp` opens the screen on its own
(``labconsole alfworld play``); the screen needs nothing of the lab console's run screen.
"""

from __future__ import annotations

import json
from typing import Any, Callable

from textual import work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Grid
from textual.screen import Screen
from textual.widgets import Footer, Header, Input, Static

from agents.household.episode import command_action
from agents.safety.approval import ApprovalPolicy, Approver, InteractiveApprover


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

    def __init__(self, run_episode: Callable[[Approver, Callable[[dict[str, Any]], None]], Any]):
        """`run_episode(approver, subscriber)` plays the episode (in a worker) and returns its result."""
        super().__init__()
        self._run_episode = run_episode
        # A person decides every command (mode ``always``); a deny rule would still refuse first.
        self.approver = InteractiveApprover(ApprovalPolicy("always"))
        self.approver.on_request = self._on_request
        #: The command awaiting the person's decision (action and context), None while none does.
        self.pending: dict[str, Any] | None = None
        self.result: Any = None
        self.events: list[dict[str, Any]] = []

    def on_unmount(self) -> None:
        self.approver.cancelled = True  # a waiting decision becomes a veto, so the episode ends on its own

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
        result = self._run_episode(self.approver, self._on_event)
        if not self.approver.cancelled:
            self.app.call_from_thread(self._finished, result)

    # ---------------------------------------------------------------- worker side

    def _on_event(self, event: dict[str, Any]) -> None:
        if not self.approver.cancelled:
            self.app.call_from_thread(self._show_event, event)

    def _on_request(self, act: dict[str, Any], context: dict[str, Any]) -> None:
        if not self.approver.cancelled:
            self.app.call_from_thread(self._ask, {**context, "command": act["command"], "action": act})

    # ---------------------------------------------------------------- UI side

    def _ask(self, p: dict[str, Any]) -> None:
        self.pending = p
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

    def _decide(self, kind: str, command: str | None, reason: str) -> None:
        if self.pending is None:
            return
        self.pending = None
        # An edit is the command the person typed, as an action of its own (gated again).
        self.approver.resolve(kind, action=command_action(command) if command else None, reason=reason)

    def action_approve(self) -> None:
        self._decide("approve", None, "approved by a person")

    def action_veto(self) -> None:
        self._decide("veto", None, "vetoed by a person")

    def action_edit(self) -> None:
        if self.pending is None:
            return
        box = self.query_one("#edit", Input)
        box.value = self.pending["command"]
        box.disabled = False
        box.add_class("editing")
        box.focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.input.remove_class("editing")
        event.input.disabled = True
        command = " ".join(event.value.strip().lower().split())
        if command:
            self._decide("edit", command, "edited by a person")
        else:  # nothing typed: the command as proposed
            self._decide("approve", None, "approved by a person")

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
