"""Python for notebooks: run trials of the embedded lab, read their results, events and bank.

    from labconsole import api

    with api.Lab(memory="runs/bank.duckdb") as lab:          # one lab and its bank
        trial = lab.run("ph", target=5.0, seed=1, record="runs/")
        trial.success, trial.additions, trial.lab_time_s, trial.final
        t, ph = trial.series("ph")                         # readings over lab time (s)
        trial.report("runs/report-1")                      # the recordings report, from its MCAP file
        lab.sql("SELECT kind, text, score FROM experiences").rows

A trial runs headless with every action the gate passes approved (no person to ask), exactly as
``labconsole run --headless`` does, through the same session and trial loop; its readings come
at the instruments' own rate (0.1 s of lab time). The lab keeps its hidden profile across the
trials of one :class:`Lab`, so a notebook sees the agent learn. docs/notebooks/ has an example.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Lab", "Table", "Trial", "open_recording"]


@dataclass(frozen=True)
class Table:
    """A query's result: ``columns`` and ``rows`` (tuples); :meth:`to_dicts` for one dict a row."""

    columns: list[str]
    rows: list[tuple]

    def to_dicts(self) -> list[dict[str, Any]]:
        return [dict(zip(self.columns, r)) for r in self.rows]

    def column(self, name: str) -> list[Any]:
        i = self.columns.index(name)
        return [r[i] for r in self.rows]

    def __len__(self) -> int:
        return len(self.rows)


@dataclass
class Trial:
    """One finished trial: its summary (``result``, what ``run --json`` prints) and its events."""

    result: dict[str, Any]
    events: list[dict[str, Any]] = field(default_factory=list, repr=False)

    trial_id = property(lambda self: self.result["trial_id"])
    success = property(lambda self: bool(self.result.get("success")))
    additions = property(lambda self: self.result.get("additions"))
    gate_intercepts = property(lambda self: self.result.get("gate_intercepts"))
    lab_time_s = property(lambda self: self.result.get("lab_time_s"))
    final = property(lambda self: self.result.get("final") or {})
    recording = property(lambda self: self.result.get("recording"))

    def of_type(self, type_: str) -> list[dict[str, Any]]:
        """The events of one type (``dispatch``, ``gate``, ``memory``, ...), in order."""
        return [e for e in self.events if e["type"] == type_]

    def series(self, quantity: str) -> tuple[list[float], list[float]]:
        """(lab times s, values) of ``ph``, ``ec_us_cm`` or ``balance_g`` from the sensor events."""
        xs, ys = [], []
        for e in self.of_type("sensor"):
            value = e["data"].get(quantity)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                xs.append(float(e["t_lab"]))
                ys.append(float(value))
        return xs, ys

    def memory_changes(self) -> list[dict[str, Any]]:
        """What the trial changed in the bank (op, experience id, score change, reason)."""
        return [e["data"] for e in self.of_type("memory")]

    def report(self, out: str | Path) -> list[Path]:
        """Write the trial's report (report.md, curves.png, pour.png, CSVs) into ``out``; needs a recording."""
        from labconsole.trial_report import write_report

        if not self.recording:
            raise ValueError("this trial was not recorded: run it with record='FOLDER' to get a report")
        return write_report(self.recording, out).files


class Lab:
    """The embedded lab (its hidden profile kept across trials) and an optional experience bank.

    Args:
        memory: The bank file (created if missing; its folder must exist); None: no bank, the
            trials neither retrieve nor keep experience.
        lab_id: Which lab (its hidden profile persists per id).
        profile_seed: Seed of the lab's hidden profile.
    """

    def __init__(self, memory: str | Path | None = None, lab_id: str = "lab-1", profile_seed: int = 0) -> None:
        from labconsole.commands._checks import check_bank
        from labconsole.session import RunSpec, Session, goal_for

        self.memory = str(memory) if memory is not None else None
        check_bank(self.memory)
        self.lab_id, self.profile_seed = lab_id, profile_seed
        self.session = Session.open(RunSpec(goal=goal_for("ph"), lab_id=lab_id, profile_seed=profile_seed, memory=self.memory))

    def run(self, task: str = "ph", *, target: float | None = None, tolerance: float = 0.2, target_ec: float | None = None,
            ec_tolerance: float = 30.0, liquid: str | None = None, mass: float | None = None, method: str = "labevolver",
            policy: str = "planner", seed: int = 1, max_steps: int = 120, record: str | Path | None = None,
            camera_events: bool = False) -> Trial:
        """Run one trial to its end and return it. The goal's values are checked as the CLI
        checks them (ValueError naming the value); ``record`` is a folder or ``.mcap`` file."""
        from labconsole.commands._checks import check_goal, check_recording_target
        from labconsole.session import RunSpec, goal_for, run_trial

        goal = goal_for(task, target=target, tolerance=tolerance, target_ec=target_ec, ec_tolerance=ec_tolerance, liquid=liquid, mass=mass)
        check_goal(goal)
        check_recording_target(str(record) if record is not None else None)
        spec = RunSpec(goal=goal, method=method, policy=policy, seed=seed, max_steps=max_steps, lab_id=self.lab_id, profile_seed=self.profile_seed,
                       memory=self.memory, record=str(record) if record is not None else None, camera_events=camera_events, sensor_samples=True)
        events: list[dict[str, Any]] = []
        result = run_trial(self.session, spec, subscribers=[events.append])
        return Trial(result.to_dict(), events)

    def sql(self, query: str, params: list[Any] | None = None) -> Table:
        """One read-only query on the bank (as ``labconsole sql``)."""
        if self.session.bank is None:
            raise ValueError("this Lab has no bank: give Lab(memory='FILE.duckdb')")
        columns, rows = self.session.bank.sql(query, params)
        return Table(list(columns), [tuple(r) for r in rows])

    def close(self) -> None:
        """Let go of the lab and the bank."""
        self.session.close()

    def __enter__(self) -> "Lab":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_recording(path: str | Path) -> Any:
    """A recorded trial folded into a :class:`labconsole.trial_report.TrialRecord` (sensors,
    gate verdicts, decisions, dispatches, experience, memory changes)."""
    from labconsole.trial_report import read_trial

    return read_trial(path)
