"""The fields of the New-trial form, declared in one place.

Each :class:`TrialField` says what the person types or picks, where its first value comes from
(the running trial's spec), and when it applies (a pour's liquid only for ``pour``; the LLM's
endpoint only for the ``llm`` policy). The dialog builds its widgets from :data:`TRIAL_FIELDS`
and hands the values of the fields that apply to :func:`labconsole.app.screens.new_trial.build_spec`,
so a new choice is one entry here and one argument there (the lab variants are one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

from agents.goals import DEFAULT_LIQUID, POUR_LIQUIDS, TASKS
from agents.methods import METHODS
from labconsole.runtime.pacing import SPEEDS, speed_label

#: The values the form holds now, by field key.
Values = dict[str, str]


def _text(x: Any) -> str:
    return "" if x is None else f"{x:g}" if isinstance(x, float) else str(x)


def _goal(attr: str, default: Any = None) -> Callable[[Any, Any], str]:
    return lambda spec, speed: _text(getattr(getattr(spec, "goal", None), attr, default) if spec is not None else default)


def _spec(attr: str, default: Any = None) -> Callable[[Any, Any], str]:
    return lambda spec, speed: _text(getattr(spec, attr, default) if spec is not None else default)


def _llm(key: str) -> Callable[[Any, Any], str]:
    return lambda spec, speed: str((getattr(spec, "llm", None) or {}).get(key, ""))


def _for_tasks(*tasks: str) -> Callable[[Values], bool]:
    return lambda values: values.get("task", "ph") in tasks


@dataclass(frozen=True)
class TrialField:
    """One field of the New-trial form.

    Attributes:
        key: The name :func:`build_spec` reads (the widget id is ``nt-`` + key with dashes).
        label: What the form says beside it.
        initial: Its first value, from the running trial's spec and speed.
        choices: ``(shown, value)`` pairs for a pick list; None for a text field.
        placeholder: Greyed hint in an empty text field.
        applies: When the field is shown and read (None: always).
    """

    key: str
    label: str
    initial: Callable[[Any, Any], str]
    choices: Sequence[tuple[str, str]] | None = None
    placeholder: str = ""
    applies: Callable[[Values], bool] | None = None

    @property
    def widget_id(self) -> str:
        return "nt-" + self.key.replace("_", "-")

    def shown(self, values: Values) -> bool:
        return self.applies is None or self.applies(values)


TRIAL_FIELDS: tuple[TrialField, ...] = (
    TrialField("task", "task", _goal("task", "ph"), choices=[(t, t) for t in TASKS]),
    TrialField("target", "target pH", _goal("target_ph", 5.0), placeholder="ph: 5.0, phec: 6.0", applies=_for_tasks("ph", "phec")),
    TrialField("tolerance", "pH tolerance", _goal("ph_tolerance", 0.2), applies=_for_tasks("ph", "phec")),
    TrialField("target_ec", "target EC uS/cm", _goal("target_ec_us_cm"), placeholder="300", applies=_for_tasks("phec")),
    TrialField("ec_tolerance", "EC tolerance", _goal("ec_tolerance_us_cm", 30.0), applies=_for_tasks("phec")),
    TrialField("liquid", "liquid", lambda spec, speed: getattr(getattr(spec, "goal", None), "liquid", None) or DEFAULT_LIQUID,
               choices=[(x, x) for x in POUR_LIQUIDS], applies=_for_tasks("pour")),
    TrialField("mass", "mass g", _goal("target_mass_g"), placeholder="20", applies=_for_tasks("pour")),
    TrialField("variants", "lab variants", lambda spec, speed: ",".join(getattr(spec, "variants", None) or ()),
               placeholder="plain bench; e.g. tube_low"),
    TrialField("method", "method", _spec("method", "labevolver"), choices=[(m, m) for m in METHODS]),
    TrialField("policy", "policy", _spec("policy", "planner"), choices=[("planner (offline)", "planner"), ("LLM endpoint", "llm")]),
    TrialField("llm_base_url", "LLM base URL", _llm("base_url"), placeholder="http://127.0.0.1:8080/v1", applies=lambda v: v.get("policy") == "llm"),
    TrialField("llm_model", "LLM model", _llm("model"), placeholder="model name", applies=lambda v: v.get("policy") == "llm"),
    TrialField("llm_key_env", "LLM key variable", lambda spec, speed: "", placeholder="OPENAI_API_KEY (the variable's name)",
               applies=lambda v: v.get("policy") == "llm"),
    TrialField("llm_mode", "LLM mode", lambda spec, speed: str((getattr(spec, "llm", None) or {}).get("mode", "auto")),
               choices=[(m, m) for m in ("auto", "tools", "json")], applies=lambda v: v.get("policy") == "llm"),
    TrialField("seed", "seed", _spec("seed", 1)),
    TrialField("max_steps", "max steps", _spec("max_steps", 120)),
    TrialField("speed", "speed", lambda spec, speed: speed_label(speed), choices=[(speed_label(x), speed_label(x)) for x in SPEEDS]),
)

#: Which field a goal problem (agents.goals.goal_problems) is about, by how its sentence starts.
PROBLEM_FIELDS = (("target pH", "target"), ("pH tolerance", "tolerance"), ("target EC", "target_ec"), ("EC tolerance", "ec_tolerance"),
                  ("target mass", "mass"), ("unknown liquid", "liquid"), ("seed", "seed"), ("max steps", "max_steps"), ("speed", "speed"),
                  ("mass", "mass"), ("EC", "target_ec"), ("LLM key variable", "llm_key_env"),
                  ("lab variants", "variants"))


def field_of(problem: str) -> str | None:
    """The key of the field a problem sentence names (None: no one field)."""
    for start, key in PROBLEM_FIELDS:
        if problem.startswith(start):
            return key
    return None
