"""New-trial dialog: the trial's fields (screens/trial_form.py) beside its plan, before anything moves."""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from typing import Any

from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical, VerticalScroll
from textual.message import Message
from textual.widgets import Button, Input, Label, Select, Static

from agents.goals import POUR_LIQUIDS, goal_problems
from labconsole.app.screens.dialog import Dialog, dialog_foot
from labconsole.app.screens.trial_form import TRIAL_FIELDS, field_of
from labconsole.runtime.pacing import parse_speed
from labconsole.session import RunSpec, goal_for, llm_endpoint

LIQUIDS = POUR_LIQUIDS
#: Seconds the form must rest before its plan is worked out again.
PLAN_DEBOUNCE_S = 0.4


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
        key_env = fields.get("llm_key_env", "").strip() or "OPENAI_API_KEY"
        if not key_env.replace("_", "a").isalnum() or key_env[0].isdigit():
            raise ValueError(f"LLM key variable: {key_env!r} is not the name of an environment variable (give its name, never the key)")
        llm = llm_endpoint(fields.get("llm_base_url") or os.environ.get("LABCONSOLE_LLM_BASE_URL", "http://127.0.0.1:8080/v1"),
                           fields.get("llm_model") or os.environ.get("LABCONSOLE_LLM_MODEL", "default"), api_key_env=key_env,
                           mode=fields.get("llm_mode") or "auto")
    chosen = dict(goal=goal, method=fields.get("method", "labevolver"), policy=policy, seed=1 if seed is None else seed,
                  max_steps=120 if max_steps is None else max_steps, llm=llm, variants=lab_variants(fields.get("variants", "")))
    # The running trial's spec keeps who answers requests for help (the person, unless --assistant).
    return replace(base, **chosen) if base is not None else RunSpec(**chosen)


def lab_variants(text: str) -> tuple[str, ...]:
    """``"out_of_reach, probe_dirty"`` -> the variants, checked (``sim.variants``); empty: the plain
    bench. ValueError starts ``lab variants:`` and names the known ones for an unknown name."""
    from sim.variants import parse_variants

    try:
        return parse_variants(text)
    except ValueError as exc:
        raise ValueError(f"lab variants: {exc}") from None


class PlanReady(Message, bubble=False):
    """The plan of the trial the form describes (``lines``), or why there is none (``error``)."""

    def __init__(self, key: tuple[Any, ...], lines: list[str], error: str | None = None) -> None:
        super().__init__()
        self.key, self.lines, self.error = key, lines, error


class NewTrialScreen(Dialog[NewTrial | None]):
    """Start another trial on the same lab; ctrl+s starts it, Esc cancels.

    The form (its fields are :data:`TRIAL_FIELDS`) scrolls; beside it (below it on a narrow
    terminal) the plan of the trial it describes: the bench, the first pass and an estimate
    (``labconsole/trial_plan.py``), worked out in a thread each time the form rests.
    """

    BINDINGS = [
        Binding("ctrl+s", "start", "Start trial", id="new_trial.start", tooltip="Stop the running trial (if any) and start this one"),
        Binding("escape", "cancel", "Cancel", id="new_trial.cancel", tooltip="Close without starting a trial"),
    ]

    def __init__(self, spec: Any = None, speed: float | None = None) -> None:
        super().__init__()
        self.base, self.speed = spec, speed
        self.plan_lines: list[str] = []
        self._plan_timer: Any = None
        self._plan_key: tuple[Any, ...] | None = None

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog", id="new-trial"):
            yield Label("New trial: ctrl+s starts it (a running trial is stopped first), Esc cancels.", classes="dialog-title")
            with Horizontal(id="nt-columns"):
                with VerticalScroll(id="nt-form"):
                    with Grid(id="new-trial-grid", classes="form"):
                        for f in TRIAL_FIELDS:
                            value = f.initial(self.base, self.speed)
                            yield Label(f.label, id=f"{f.widget_id}-label")
                            if f.choices is not None:
                                yield Select(list(f.choices), value=value, allow_blank=False, id=f.widget_id, compact=True)
                            else:
                                yield Input(value, id=f.widget_id, placeholder=f.placeholder, compact=True)
                with VerticalScroll(id="nt-plan") as plan:
                    plan.border_title = "Plan"
                    yield Static("working out the plan...", id="nt-plan-body")
            yield from dialog_foot("nt-error", [Button("Start", variant="primary", id="nt-start"), Button("Cancel", id="nt-cancel")])

    def on_mount(self) -> None:
        super().on_mount()
        self._apply_fields()
        self.query_one(f"#{TRIAL_FIELDS[0].widget_id}").focus()  # the first field, not its scroll container
        self._plan_soon()

    # ------------------------------------------------------------------ the form

    def _all_values(self) -> dict[str, str]:
        out = {}
        for f in TRIAL_FIELDS:
            w = self.query_one(f"#{f.widget_id}")
            out[f.key] = w.value if isinstance(w, Input) else str(w.value)  # type: ignore[union-attr]
        return out

    def fields(self) -> dict[str, str]:
        """The values of the fields that apply to the trial as it stands (a pH trial has no mass)."""
        values = self._all_values()
        return {f.key: values[f.key] for f in TRIAL_FIELDS if f.shown(values)}

    def _apply_fields(self) -> None:
        """Show the fields that apply to the chosen task and policy, hide the rest."""
        values = self._all_values()
        for f in TRIAL_FIELDS:
            shown = f.shown(values)
            self.query_one(f"#{f.widget_id}").display = shown
            self.query_one(f"#{f.widget_id}-label").display = shown

    def on_select_changed(self, event: Select.Changed) -> None:
        self._apply_fields()
        self._plan_soon()

    def on_input_changed(self, event: Input.Changed) -> None:
        event.input.remove_class("-invalid")
        self._plan_soon()

    # ------------------------------------------------------------------ the plan

    def _plan_soon(self) -> None:
        if self._plan_timer is not None:
            self._plan_timer.stop()
        self._plan_timer = self.set_timer(PLAN_DEBOUNCE_S, self._plan_now)

    def _plan_now(self) -> None:
        try:
            spec = build_spec(self.fields(), self.base)
        except ValueError as exc:
            self._show_plan([], f"no plan until the form is right: {exc}")
            return
        key = (spec.goal.to_dict().__repr__(), spec.method, spec.max_steps, spec.lab_id, spec.profile_seed, spec.variants)
        if key == self._plan_key:
            return
        self._plan_key = key
        self._work_out_plan(key, spec)

    @work(thread=True, exclusive=True, exit_on_error=False, group="plan", description="work out the trial's plan")
    def _work_out_plan(self, key: tuple[Any, ...], spec: RunSpec) -> None:
        import json
        import subprocess

        from labconsole.trial_plan import TrialPlan, past_trials, plan_command

        try:
            # `labconsole plan` in a process of its own: building the bench (MuJoCo) in this one
            # would hold the interpreter lock and freeze the keys for seconds.
            done = subprocess.run(plan_command(spec.goal, spec.method, spec.max_steps, spec.lab_id, spec.profile_seed, spec.variants),
                                  capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
            if done.returncode != 0:
                raise RuntimeError(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit status {done.returncode}")
            plan = TrialPlan.from_dict(json.loads(done.stdout))
            bank = self._bank()
            if bank is not None:
                plan.past = past_trials(bank, spec.goal.task, spec.method)
            self.post_message(PlanReady(key, plan.lines()))
        except Exception as exc:  # the plan is advice: its failure must not stop a trial
            self.post_message(PlanReady(key, [], f"no plan: {exc}"))

    def _bank(self) -> Any:
        try:
            return self.app.bank()  # type: ignore[attr-defined]
        except Exception:
            return None  # no bank: the plan has no past trials to lean on

    def on_plan_ready(self, message: PlanReady) -> None:
        if message.key == self._plan_key:
            self._show_plan(message.lines, message.error)

    def _show_plan(self, lines: list[str], error: str | None = None) -> None:
        self.plan_lines = lines
        self.query_one("#nt-plan-body", Static).update(error or "\n".join(lines))

    # ------------------------------------------------------------------ start / cancel

    def action_start(self) -> None:
        fields = self.fields()
        try:
            spec = build_spec(fields, self.base)
            speed = parse_speed(fields.get("speed", "max"))
        except ValueError as exc:
            key = field_of(str(exc))
            widget = self.query_one("#nt-" + key.replace("_", "-")) if key else None
            self.show_error("nt-error", f"Not started: {exc}", widget if widget is not None and widget.display else None)
            return
        self.dismiss(NewTrial(spec, speed))

    def action_cancel(self) -> None:
        self.dismiss(None)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "nt-start":
            self.action_start()
        else:
            self.dismiss(None)
