"""New-trial dialog: task, goal values, method, policy (planner or an LLM endpoint), seed, speed."""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from typing import Any

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical
from textual.widgets import Button, Input, Label, Select, Static

from agents.goals import DEFAULT_LIQUID, POUR_LIQUIDS, TASKS, goal_problems
from agents.methods import METHODS
from labconsole.app.screens.dialog import Dialog
from labconsole.runtime.pacing import SPEEDS, parse_speed, speed_label
from labconsole.session import RunSpec, goal_for, llm_endpoint

LIQUIDS = POUR_LIQUIDS


@dataclass(frozen=True)
class NewTrial:
    """The dialog's answer."""

    spec: RunSpec
    speed: float | None


def build_spec(fields: dict[str, str], base: RunSpec | None = None) -> RunSpec:
    """A RunSpec from the dialog's text fields; ValueError names what to fix.

    The goal comes from :func:`labconsole.session.goal_for`, as the CLI's does; ``base`` (the
    running trial's spec) gives the lab, bank and recording to keep.
    """

    def number(name: str, label: str, cast: type = float) -> Any:
        text = fields.get(name, "").strip()
        if not text:
            return None
        try:
            return cast(text)
        except ValueError:
            raise ValueError(f"{label}: {text!r} is not a {'whole ' if cast is int else ''}number") from None

    seed, max_steps = number("seed", "seed", int), number("max_steps", "max steps", int)
    if max_steps is not None and max_steps < 1:
        raise ValueError("max steps: at least 1")
    tolerance, ec_tolerance = number("tolerance", "pH tolerance"), number("ec_tolerance", "EC tolerance")
    goal = goal_for(fields.get("task", "ph"), target=number("target", "target pH"), tolerance=0.2 if tolerance is None else tolerance,
                    target_ec=number("target_ec", "target EC"), ec_tolerance=30.0 if ec_tolerance is None else ec_tolerance,
                    liquid=fields.get("liquid") or None, mass=number("mass", "mass"))
    if problems := goal_problems(goal):  # the same checks as the CLI's, before any trial starts
        raise ValueError("; ".join(problems))
    policy = fields.get("policy", "planner")
    llm = {}
    if policy == "llm":
        llm = llm_endpoint(fields.get("llm_base_url") or os.environ.get("LABCONSOLE_LLM_BASE_URL", "http://127.0.0.1:8080/v1"),
                           fields.get("llm_model") or os.environ.get("LABCONSOLE_LLM_MODEL", "default"))
    chosen = dict(goal=goal, method=fields.get("method", "labevolver"), policy=policy, seed=1 if seed is None else seed,
                  max_steps=120 if max_steps is None else max_steps, llm=llm)
    return replace(base, **chosen) if base is not None else RunSpec(**chosen)


class NewTrialScreen(Dialog[NewTrial | None]):
    """Start another trial on the same lab; ctrl+s starts it, Esc cancels."""

    BINDINGS = [
        Binding("ctrl+s", "start", "Start trial", id="new_trial.start", tooltip="Stop the running trial (if any) and start this one"),
        Binding("escape", "cancel", "Cancel", id="new_trial.cancel", tooltip="Close without starting a trial"),
    ]

    def __init__(self, spec: Any = None, speed: float | None = None) -> None:
        super().__init__()
        self.base, self.speed = spec, speed

    def compose(self) -> ComposeResult:
        s, g = self.base, getattr(self.base, "goal", None)

        def val(x: Any) -> str:
            return "" if x is None else f"{x:g}" if isinstance(x, float) else str(x)

        with Vertical(classes="dialog", id="new-trial"):
            yield Label("New trial: ctrl+s starts it (a running trial is stopped first), Esc cancels.", classes="dialog-title")
            with Grid(id="new-trial-grid"):
                yield Label("task")
                yield Select([(t, t) for t in TASKS], value=getattr(g, "task", "ph"), allow_blank=False, id="nt-task")
                yield Label("target pH")
                yield Input(val(getattr(g, "target_ph", 5.0)), id="nt-target", placeholder="ph: 5.0, phec: 6.0")
                yield Label("pH tolerance")
                yield Input(val(getattr(g, "ph_tolerance", 0.2)), id="nt-tolerance")
                yield Label("target EC uS/cm")
                yield Input(val(getattr(g, "target_ec_us_cm", None)), id="nt-target-ec", placeholder="phec: 300")
                yield Label("EC tolerance")
                yield Input(val(getattr(g, "ec_tolerance_us_cm", 30.0)), id="nt-ec-tolerance")
                yield Label("liquid (pour)")
                yield Select([(x, x) for x in LIQUIDS], value=getattr(g, "liquid", None) or DEFAULT_LIQUID, allow_blank=False, id="nt-liquid")
                yield Label("mass g (pour)")
                yield Input(val(getattr(g, "target_mass_g", None)), id="nt-mass", placeholder="20")
                yield Label("method")
                yield Select([(m, m) for m in METHODS], value=getattr(s, "method", "labevolver"), allow_blank=False, id="nt-method")
                yield Label("policy")
                yield Select([("planner (offline)", "planner"), ("LLM endpoint", "llm")], value=getattr(s, "policy", "planner"), allow_blank=False, id="nt-policy")
                yield Label("LLM base URL")
                yield Input((getattr(s, "llm", None) or {}).get("base_url", ""), id="nt-llm-base-url", placeholder="http://127.0.0.1:8080/v1")
                yield Label("LLM model")
                yield Input((getattr(s, "llm", None) or {}).get("model", ""), id="nt-llm-model", placeholder="model name")
                yield Label("seed")
                yield Input(val(getattr(s, "seed", 1)), id="nt-seed")
                yield Label("max steps")
                yield Input(val(getattr(s, "max_steps", 120)), id="nt-max-steps")
                yield Label("speed")
                yield Select([(speed_label(x), speed_label(x)) for x in SPEEDS], value=speed_label(self.speed), allow_blank=False, id="nt-speed")
            yield Static("", id="nt-error", classes="dialog-error")
            with Horizontal(classes="dialog-buttons"):
                yield Button("Start", variant="primary", id="nt-start")
                yield Button("Cancel", id="nt-cancel")

    def fields(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for w in self.query("#new-trial-grid Input, #new-trial-grid Select"):
            key = (w.id or "").removeprefix("nt-").replace("-", "_")
            out[key] = str(w.value) if not isinstance(w, Input) else w.value  # type: ignore[union-attr]
        return out

    def action_start(self) -> None:
        fields = self.fields()
        try:
            spec = build_spec(fields, self.base)
            speed = parse_speed(fields.get("speed", "max"))
        except ValueError as exc:
            self.query_one("#nt-error", Static).update(str(exc))
            return
        self.dismiss(NewTrial(spec, speed))

    def action_cancel(self) -> None:
        self.dismiss(None)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "nt-start":
            self.action_start()
        else:
            self.dismiss(None)
