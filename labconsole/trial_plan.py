"""A trial's plan before anything moves (what Opentrons' simulate gives a protocol).

The bench as its inventory sheet lists it (labware, reagents with their label strength and
stock), the steps the offline planner would take from the goal and the sheet alone (its
one-shot plan: the same code the Act method runs, with the agent's prior sample model and the
bottles' labels, never the lab's hidden profile), each atomic step with the lab time the skill
declares (``SkillSpec.lab_time_hint_s``), and what this bank's past trials of the same task and
method took. Iterating methods re-measure and dose again from each reading, so the plan says
that the first pass is what can be known in advance.

Used by ``labconsole plan`` and the New-trial dialog's plan pane.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from agents.goals import Goal

#: Atomic actions whose lab time is their own ``duration_s`` argument.
_TIMED_BY_ARG = frozenset({"stir", "wait"})
#: Controller settings a plan line leaves out (the step says what it does, not how it is tuned).
_TUNING = frozenset({"kp", "kd", "pre_stop_g", "approach_tilt_rad", "adapt", "drain_s"})


@dataclass(frozen=True)
class PlanStep:
    """One atomic action of the plan, the skill it belongs to and its expected lab time (s)."""

    intent: str
    action: dict[str, Any]
    lab_time_s: float


@dataclass(frozen=True)
class PastTrials:
    """This bank's finished trials of the same task and method (what the plan's estimate leans on)."""

    trials: int
    reached: int
    median_additions: float | None
    median_lab_time_s: float | None


@dataclass
class TrialPlan:
    """What ``plan_trial`` found: the bench, the steps, the estimate and what it rests on."""

    goal_text: str
    task: str
    method: str
    labware: list[dict[str, Any]]
    reagents: list[dict[str, Any]]
    steps: list[PlanStep]
    repeats: str  # what happens after the first pass ("" for a one-shot method)
    past: PastTrials | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def first_pass_s(self) -> float:
        """Lab time of the planned steps, by the skills' declared times, s."""
        return round(sum(s.lab_time_s for s in self.steps), 1)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrialPlan":
        """The plan back from :meth:`to_dict` (``labconsole plan --json``)."""
        past = d.get("past_trials")
        return cls(d["goal"], d["task"], d["method"], d["labware"], d["reagents"],
                   [PlanStep(s["intent"], s["action"], float(s["lab_time_s"])) for s in d["steps"]], d.get("repeats", ""),
                   PastTrials(**past) if past else None, list(d.get("notes") or []))

    def to_dict(self) -> dict[str, Any]:
        return {
            "goal": self.goal_text, "task": self.task, "method": self.method, "labware": self.labware, "reagents": self.reagents,
            "steps": [{"intent": s.intent, "action": s.action, "lab_time_s": s.lab_time_s} for s in self.steps],
            "first_pass_lab_time_s": self.first_pass_s, "repeats": self.repeats,
            "past_trials": None if self.past is None else self.past.__dict__, "notes": self.notes,
        }

    def lines(self) -> list[str]:
        """The plan as text, one line each (the CLI prints them; the dialog shows them)."""
        from labconsole.event_text import action_text

        out = [f"{self.goal_text} ({self.method})", "", "bench (inventory sheet)"]
        for item in self.labware:
            out.append(f"  {item['id']:<14} {_describe_labware(item)}")
        out.append("reagents")
        for r in self.reagents:
            label = f"{r['label_molar']:g} M on the label, " if r.get("label_molar") else ""
            out.append(f"  {r['reagent']:<14} {label}{r['stock_ml']:g} mL stock, dispensed into {r['tube']}")
        out += ["", f"steps of the first pass (~{self.first_pass_s:.0f} s lab time)"]
        for i, s in enumerate(self.steps, 1):
            shown = {**s.action, "args": {k: v for k, v in (s.action.get("args") or {}).items() if k not in _TUNING}}
            out.append(f"  {i:>2} {action_text(shown):<30} ~{s.lab_time_s:.0f} s")
        if self.repeats:
            out += ["", self.repeats]
        out += ["", "estimate"]
        if self.past is not None and self.past.trials:
            p = self.past
            lab = f"median {p.median_lab_time_s:.0f} s lab time" if p.median_lab_time_s is not None else "lab time not recorded"
            adds = f", median {p.median_additions:g} additions" if p.median_additions is not None and self.task != "pour" else ""
            out.append(f"  this bank's {p.trials} past {self.method} {self.task} trial{'s' if p.trials != 1 else ''}: {p.reached} reached the goal, {lab}{adds}")
        else:
            out.append(f"  no past {self.method} {self.task} trial in the bank: the first pass alone is ~{self.first_pass_s:.0f} s")
        out += [f"  {n}" for n in self.notes]
        return out


def _describe_labware(item: dict[str, Any]) -> str:
    parts = [item["kind"].replace("_", " ")] if item["kind"] not in item["id"] else []
    if item.get("capacity_ml"):
        parts.append(f"{item['capacity_ml']:g} mL")
    if item.get("location"):
        parts.append(f"at {item['location']}")
    if item.get("contents") == "sample":
        parts.append(f"sample {item.get('sample_ml', 0):g} mL")
    elif item.get("contents"):
        parts.append(str(item["contents"]))
    if item.get("liquid"):
        parts.append(f"holds {item['liquid']}")
    if item.get("reagent"):
        parts.append(str(item["reagent"]))
    return ", ".join(parts)


def plan_command(goal: Goal, method: str, max_steps: int, lab_id: str = "lab-1", profile_seed: int = 0, variants: tuple[str, ...] = ()) -> list[str]:
    """``labconsole plan ... --json`` for this trial (no bank): what the console runs in a
    process of its own, so building the bench (MuJoCo) never holds the UI's interpreter."""
    import sys

    args = [sys.executable, "-m", "labconsole.cli", "plan", "--task", goal.task, "--method", method, "--max-steps", str(max_steps),
            "--lab-id", lab_id, "--profile-seed", str(profile_seed), "--json"]
    if goal.task in ("ph", "phec"):
        args += ["--target", repr(goal.target_ph), "--tolerance", repr(goal.ph_tolerance)]
    if goal.task == "phec":
        args += ["--target-ec", repr(goal.target_ec_us_cm), "--ec-tolerance", repr(goal.ec_tolerance_us_cm)]
    if goal.task == "pour":
        args += ["--liquid", str(goal.liquid), "--mass", repr(goal.target_mass_g)]
    if variants:
        args += ["--variant", ",".join(variants)]
    return args


def bench_inventory(goal: Goal, lab_id: str = "lab-1", profile_seed: int = 0, variants: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """The inventory sheet of the goal's scenario, from a lab built for it (no camera) with the
    lab ``variants`` (``sim.variants``) applied, in s ~1."""
    from sim import Lab, LabCfg
    from sim.variants import apply_variants

    scenario = f"pour:{goal.liquid}" if goal.task == "pour" else goal.task
    lab = Lab(apply_variants(tuple(variants), LabCfg(lab_id=lab_id, profile_seed=profile_seed, camera=False)), seed=1, scenario=scenario)
    try:
        return lab.inventory()
    finally:
        lab.close()


def plan_trial(goal: Goal, method: str, inventory: list[dict[str, Any]], *, max_steps: int = 120, bank: Any = None) -> TrialPlan:
    """The plan of a trial of ``goal`` by ``method`` on the bench ``inventory`` lists.

    Args:
        goal: The trial's goal.
        method: ``act``, ``react``, ``inner`` or ``labevolver`` (the estimate's past trials are this method's).
        inventory: The inventory sheet (``sim.Lab.inventory()``, :func:`bench_inventory`).
        max_steps: The trial's step limit (named in what happens after the first pass).
        bank: An experience bank to read past trials from (read-only SQL), or None.
    """
    steps = _first_pass(goal, inventory)
    labware = [i for i in inventory if i["kind"] != "station"]
    reagents = [{"reagent": i["reagent"], "label_molar": i.get("label_molar"), "stock_ml": i.get("stock_ml", 0.0), "tube": i.get("tube")}
                for i in inventory if i["kind"] == "station"]
    plan = TrialPlan(goal.text(), goal.task, method, labware, reagents, steps, _repeats(goal, method, inventory, max_steps))
    if bank is not None:
        plan.past = past_trials(bank, goal.task, method)
    plan.notes.append("times are the skills' own estimates (labconsole skills --json); the lab's hidden profile is not consulted")
    return plan


def _first_pass(goal: Goal, inventory: list[dict[str, Any]]) -> list[PlanStep]:
    """The planner's one-shot plan (the Act method's), from the goal and the sheet alone."""
    from agents.methods import get_method
    from agents.policies.operator import OperatorContext
    from agents.policies.planner import PlannerPolicy
    from agents.skills.labskill import ALL_SKILLS
    from agents.state import LabState

    policy = PlannerPolicy()
    policy.reset(goal, get_method("act"))
    ctx = OperatorContext(goal=goal, state=LabState(), inventory={i["id"]: i for i in inventory}, skills=list(ALL_SKILLS.values()))
    first = policy.propose(ctx)
    planned = [(first.intent, first.action), *policy.queue]
    return [PlanStep(intent, act, _seconds([act])) for intent, act in planned if act.get("action") != "finish"]


def _seconds(actions: list[dict[str, Any]]) -> float:
    """Lab time of atomic ``actions`` by the skills' declared times, s."""
    from agents.skills.labskill import ALL_SKILLS

    return sum(float((a.get("args") or {}).get("duration_s", 0.0)) if a["action"] in _TIMED_BY_ARG else ALL_SKILLS[a["action"]].lab_time_hint_s
               for a in actions if a["action"] in ALL_SKILLS)


def _repeats(goal: Goal, method: str, inventory: list[dict[str, Any]], max_steps: int) -> str:
    from agents.skills.labskill import expand

    if method == "act":
        return "then it stops: Act plans once and does not re-measure to correct"
    if goal.task == "pour":
        return f"then it checks the balance and pours again only if the mass is short (at most {max_steps} steps)"
    sheet = {i["id"]: i for i in inventory}
    one_more = expand({"action": "add_reagent", "args": {"reagent": "HCl", "mass_g": 0.1, "target": "beaker"}}, sheet) + \
        expand({"action": "measure_solution", "args": {"target": "beaker", "quantities": ["ph", "ec"]}}, sheet)
    return (f"then it doses again from each reading until the goal holds (at most {max_steps} steps): "
            f"each further addition is {len(one_more)} steps, ~{_seconds(one_more):.0f} s")


def past_trials(bank: Any, task: str, method: str) -> PastTrials:
    """Finished trials of ``task`` by ``method`` in ``bank``: how many, how many reached the goal,
    median additions and lab time (s)."""
    _, rows = bank.sql(
        "SELECT count(*), count(*) FILTER (WHERE success), median(CAST(metrics->>'additions' AS DOUBLE)), "
        "median(CAST(metrics->>'lab_time_s' AS DOUBLE)) FROM trials WHERE task = ? AND method = ? AND success IS NOT NULL",
        [task, method])
    n, reached, adds, lab = rows[0]
    return PastTrials(int(n), int(reached or 0), None if adds is None else round(float(adds), 1), None if lab is None else round(float(lab), 1))
