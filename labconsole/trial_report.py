"""A trial report a researcher can send, from the trial's MCAP recording alone.

``labconsole recordings report FILE --out DIR`` writes into DIR:

- ``report.md``: goal, outcome, additions, gate intercepts and vetoes, the readings, the gate's
  verdicts (every block with its remedy), the decisions (who approved, vetoed or edited what,
  and why), the experience the trial retrieved and used, and what it changed in the bank;
- ``curves.png``: pH, EC and balance over lab time (goal bands, settled readings marked);
- ``pour.png``: the balance during each pour against its target (trials that pour);
- ``sensors.csv``: every instrument reading (lab time, balance, pH, EC);
- ``steps.csv``: one row per step (action, gate verdict, decision, dispatch result).

Everything comes from the recorded event stream (docs/contracts.md); a recording cut short or
interrupted gets a report of what it holds, marked as such.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from labconsole.event_text import action_text, outcome_text

#: Files a report consists of (``pour.png`` only for a trial that poured).
REPORT_FILES = ("report.md", "curves.png", "pour.png", "sensors.csv", "steps.csv")


@dataclass
class Pour:
    """One pour: its step, lab-time window (s), target and what the balance showed (g)."""

    step: int
    t_start: float
    t_end: float
    target_g: float
    ok: bool
    feedback: dict[str, Any]


@dataclass
class TrialRecord:
    """What one trial's recording says, folded from its events in order."""

    path: Path
    start: dict[str, Any] = field(default_factory=dict)
    end: dict[str, Any] | None = None
    interrupted: str | None = None  # why, when the stream says it was cut off
    gate: list[dict[str, Any]] = field(default_factory=list)
    decisions: list[dict[str, Any]] = field(default_factory=list)
    dispatches: list[dict[str, Any]] = field(default_factory=list)
    proposals: dict[int, dict[str, Any]] = field(default_factory=dict)
    retrievals: list[dict[str, Any]] = field(default_factory=list)
    memory: list[dict[str, Any]] = field(default_factory=list)
    sensors: list[tuple[float, Any, Any, Any, Any]] = field(default_factory=list)  # t, balance g, stable, pH, EC
    measures: list[tuple[float, Any, Any]] = field(default_factory=list)  # t, pH, EC (settled)
    state: dict[str, Any] | None = None  # the last Observer state
    t_lab_end: float = 0.0
    t_wall: tuple[float, float] | None = None

    @property
    def goal(self) -> dict[str, Any]:
        return self.start.get("goal") or {}

    @property
    def task(self) -> str:
        return str(self.start.get("task") or self.goal.get("task") or "")

    def pours(self) -> list[Pour]:
        out = []
        for d in self.dispatches:
            act = d["action"]
            if act.get("action") == "pour":
                t_end = float(d["t_lab"])
                out.append(Pour(d["step"], t_end - float(d.get("lab_time_s") or 0.0), t_end, float((act.get("args") or {}).get("mass_g") or 0.0),
                                bool(d.get("ok")), d.get("feedback") or {}))
        return out


def read_trial(path: str | Path, events: Iterable[dict[str, Any]] | None = None) -> TrialRecord:
    """Fold the recording at ``path`` (or ``events`` already read from it) into a TrialRecord."""
    from recordings import read_events

    rec = TrialRecord(Path(path))
    for e in events if events is not None else read_events(path):
        _fold(rec, e)
    return rec


def _fold(rec: TrialRecord, e: dict[str, Any]) -> None:
    t, data, step, t_lab = e["type"], e.get("data") or {}, int(e.get("step") or 0), float(e.get("t_lab") or 0.0)
    rec.t_lab_end = max(rec.t_lab_end, t_lab)
    wall = float(e.get("t_wall") or 0.0)
    rec.t_wall = (rec.t_wall[0], wall) if rec.t_wall else (wall, wall)
    if t == "trial.start":
        rec.start = data
    elif t == "trial.end":
        rec.end = data
    elif t == "sensor":
        rec.sensors.append((t_lab, data.get("balance_g"), data.get("balance_stable"), data.get("ph"), data.get("ec_us_cm")))
    elif t == "proposal":
        rec.proposals[step] = data
    elif t == "gate":
        rec.gate.append({"step": step, "t_lab": t_lab, **data, "action": (rec.proposals.get(step) or {}).get("action")})
    elif t == "decision":
        rec.decisions.append({"step": step, "t_lab": t_lab, **data})
    elif t == "dispatch":
        rec.dispatches.append({"step": step, "t_lab": t_lab, **data})
        act = data.get("action") or {}
        if data.get("ok") and act.get("action") == "measure":
            fb = data.get("feedback") or {}
            rec.measures.append((t_lab, fb.get("ph"), fb.get("ec_us_cm")))
    elif t == "retrieval":
        rec.retrievals.append({"step": step, **data})
    elif t == "memory":
        rec.memory.append({"step": step, **data})
    elif t == "state":
        rec.state = data
    elif t == "log" and data.get("name") == "trial.interrupted":
        rec.interrupted = str(data.get("message") or "interrupted")


# ---------------------------------------------------------------------------------------- the report

@dataclass
class ReportFiles:
    """What :func:`write_report` wrote (paths)."""

    folder: Path
    files: list[Path]


def write_report(path: str | Path, out: str | Path) -> ReportFiles:
    """Read the recording at ``path`` and write its report into the folder ``out`` (created;
    existing report files there are replaced). Raises RecordingError for a file that is not a
    readable recording."""
    from labconsole.trial_plots import plot_curves, plot_pours

    rec = read_trial(path)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    written = [_write_csv(folder / "sensors.csv", ["t_lab_s", "balance_g", "balance_stable", "ph", "ec_us_cm"], rec.sensors),
               _write_csv(folder / "steps.csv", STEP_COLUMNS, step_rows(rec))]
    figures = {"curves.png": plot_curves(rec, folder / "curves.png")}
    pours = rec.pours()
    stale = folder / "pour.png"
    if pours:
        figures["pour.png"] = plot_pours(rec, pours, stale)
    elif stale.exists():
        stale.unlink()  # a report written over another trial's must not keep its pour figure
    (folder / "report.md").write_text(report_markdown(rec, figures))
    return ReportFiles(folder, [folder / "report.md", *[folder / n for n in figures], *written])


def _write_csv(path: Path, header: list[str], rows: Iterable[Iterable[Any]]) -> Path:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow(["" if v is None else v for v in row])
    return path


STEP_COLUMNS = ["step", "t_lab_s", "action", "args", "gate", "gate_layer", "gate_code", "decision", "decided_by", "reason", "dispatched_ok", "fault", "lab_time_s"]


def step_rows(rec: TrialRecord) -> list[list[Any]]:
    """One row per step: the proposed action, its last gate verdict, decision and dispatch."""
    by_step: dict[int, dict[str, Any]] = {}
    for g in rec.gate:
        by_step.setdefault(g["step"], {})["gate"] = g
    for d in rec.decisions:
        by_step.setdefault(d["step"], {})["decision"] = d
    for d in rec.dispatches:
        by_step.setdefault(d["step"], {})["dispatch"] = d
    rows = []
    for step in sorted(set(by_step) | set(rec.proposals)):
        if step == 0:
            continue
        parts, proposal = by_step.get(step, {}), rec.proposals.get(step) or {}
        g, d, x = parts.get("gate") or {}, parts.get("decision") or {}, parts.get("dispatch") or {}
        act = x.get("action") or d.get("action") or proposal.get("action") or {}
        rows.append([step, x.get("t_lab", g.get("t_lab")), act.get("action"), json.dumps(act.get("args") or {}, sort_keys=True),
                     ("pass" if g.get("allowed") else "block") if g else None, g.get("layer"), g.get("code"), d.get("kind"), d.get("by"),
                     d.get("reason") or None, x.get("ok") if x else None, x.get("fault"), x.get("lab_time_s")])
    return rows


def _f(value: Any, places: int = 2) -> str:
    return "-" if not isinstance(value, (int, float)) or isinstance(value, bool) else f"{value:.{places}f}"


def _md(text: Any) -> str:
    """A table cell: no line breaks, no bare pipes."""
    return " ".join(str(text if text is not None else "").split()).replace("|", "\\|")


def report_markdown(rec: TrialRecord, figures: dict[str, Path] | None = None) -> str:
    """The report as Markdown (``figures``: name -> file written beside it)."""
    figures = figures or {}
    s, end = rec.start, rec.end or {}
    lines = [f"# Trial {s.get('trial_id') or rec.path.stem}: {s.get('goal_text') or 'goal unknown'}", ""]
    if end.get("report"):
        lines += [f"The agent's own report: *{_md(end['report'])}*", ""]
    lines += _summary_table(rec)
    lines += _additions(rec)
    lines += _readings(rec)
    if figures:
        lines += ["## Curves", ""]
        if "curves.png" in figures:
            lines += ["![pH, EC and balance over lab time](curves.png)", ""]
        if "pour.png" in figures:
            lines += ["![the balance during each pour](pour.png)", ""]
    lines += _gate(rec) + _decisions(rec) + _experience(rec) + _memory(rec)
    lines += ["## Files", "", "- `sensors.csv`: every instrument reading (lab time s, balance g, stable, pH, EC uS/cm)",
              "- `steps.csv`: one row per step (action and arguments, gate verdict, decision, dispatch result)",
              f"- the recording: `{rec.path.name}` (`labconsole replay {rec.path.name}`)", ""]
    return "\n".join(lines)


def _summary_table(rec: TrialRecord) -> list[str]:
    s, end = rec.start, rec.end
    if end is not None:
        outcome = outcome_text(end, rec.goal)
    elif rec.interrupted:
        outcome = f"INTERRUPTED: {rec.interrupted}"
    else:
        outcome = "NOT ENDED: the recording stops before the trial's end (cut short)"
    vetoes = [d for d in rec.decisions if d.get("kind") == "veto"]
    blocks = [g for g in rec.gate if not g.get("allowed")]
    human = [d for d in rec.decisions if d.get("by") == "human"]
    rows = [("outcome", f"**{_md(outcome)}**"),
            ("goal", _md(s.get("goal_text"))),
            ("task, method, policy", f"{s.get('task')}, {s.get('method')}, {s.get('policy')} (seed {s.get('seed')})"),
            ("lab", f"{s.get('lab_id')}, hidden profile {s.get('lab_profile_id')}"),
            ("additions", str((end or {}).get("additions", len((rec.state or {}).get("additions") or [])))),
            ("gate intercepts", str((end or {}).get("gate_intercepts", len(blocks)))),
            ("vetoes", f"{len(vetoes)} ({sum(1 for v in vetoes if v.get('by') == 'human')} by a person)"),
            ("decisions by a person", str(len(human))),
            ("steps", str((end or {}).get("steps", max(rec.proposals or [0])))),
            ("lab time", f"{_f((end or {}).get('lab_time_s', rec.t_lab_end), 1)} s" + (f" (wall {_f(end.get('wall_time_s'), 1)} s)" if end else "")),
            ("final", _final(end, rec.task)),
            ("recorded", _when(rec.t_wall))]
    return ["| | |", "|---|---|", *[f"| {k} | {v} |" for k, v in rows], ""]


def _final(end: dict[str, Any] | None, task: str) -> str:
    final = (end or {}).get("final") or {}
    if not final:
        return "-"
    units = {"ph": "", "ec_us_cm": " uS/cm", "balance_g": " g", "mass_g": " g"}
    names = {"ph": "pH", "ec_us_cm": "EC", "balance_g": "balance", "mass_g": "mass"}
    return ", ".join(f"{names.get(k, k)} {_f(v, 0 if k == 'ec_us_cm' else 2)}{units.get(k, '')}" for k, v in final.items() if v is not None)


def _when(span: tuple[float, float] | None) -> str:
    if not span:
        return "-"
    from datetime import datetime, timezone

    a = datetime.fromtimestamp(span[0], tz=timezone.utc)
    return f"{a.strftime('%Y-%m-%d %H:%M:%S')} UTC, {span[1] - span[0]:.1f} s of wall time"


def _additions(rec: TrialRecord) -> list[str]:
    adds = (rec.state or {}).get("additions") or []
    if not adds:
        return ["## Additions", "", "none", ""]
    lines = ["## Additions", "", "What arrived in the beaker by the balance (the agent's account), against what was asked.", "",
             "| # | lab time (s) | reagent or liquid | asked (g) | arrived (g) |", "|---|---|---|---|---|"]
    for i, a in enumerate(adds, 1):
        lines.append(f"| {i} | {_f(a.get('t_lab'), 1)} | {a.get('reagent')} | {_f(a.get('requested_g'), 3)} | {_f(a.get('mass_g'), 3)} |")
    return [*lines, ""]


def _readings(rec: TrialRecord) -> list[str]:
    if not rec.measures:
        return []
    lines = ["## Settled readings", "", "| lab time (s) | pH | EC (uS/cm) |", "|---|---|---|"]
    lines += [f"| {_f(t, 1)} | {_f(ph)} | {_f(ec, 0)} |" for t, ph, ec in rec.measures]
    return [*lines, ""]


def _gate(rec: TrialRecord) -> list[str]:
    blocks = [g for g in rec.gate if not g.get("allowed")]
    lines = ["## Gate verdicts", "", f"{len(rec.gate)} verdicts: {len(rec.gate) - len(blocks)} passed, {len(blocks)} blocked "
             "(every verdict is in `steps.csv`).", ""]
    if blocks:
        lines += ["| step | action | layer/code | field | why | remedy |", "|---|---|---|---|---|---|"]
        lines += [f"| {g['step']} | {_md(action_text(g.get('action')))} | {g.get('layer')}/{g.get('code')} | {_md(g.get('field') or '')} | "
                  f"{_md(g.get('message'))} | {_md(g.get('remedy'))} |" for g in blocks]
        lines.append("")
    return lines


def _decisions(rec: TrialRecord) -> list[str]:
    if not rec.decisions:
        return []
    by_rule: dict[str, int] = {}
    for d in rec.decisions:
        if d.get("by") != "human" and d.get("kind") == "approve":
            by_rule[str(d.get("by"))] = by_rule.get(str(d.get("by")), 0) + 1
    lines = ["## Decisions", ""]
    if by_rule:
        lines += ["Approved by rule: " + ", ".join(f"{n} by {who}" for who, n in sorted(by_rule.items())) + ".", ""]
    shown = [d for d in rec.decisions if d.get("by") == "human" or d.get("kind") != "approve"]
    if shown:
        lines += ["| step | decision | by | action | reason |", "|---|---|---|---|---|"]
        for d in shown:
            regated = d.get("regated")
            note = f" (edit re-gated: {'pass' if regated.get('allowed') else 'BLOCK ' + str(regated.get('code'))})" if regated else ""
            lines.append(f"| {d['step']} | {d.get('kind')} | {d.get('by')} | {_md(action_text(d.get('action')))} | {_md(d.get('reason') or '')}{note} |")
        lines.append("")
    return lines


def _experience(rec: TrialRecord) -> list[str]:
    texts: dict[str, tuple[str, str, float]] = {}
    for r in rec.retrievals:
        for item in r.get("experience") or []:
            texts.setdefault(item["id"], (str(item.get("kind")), str(item.get("text")), float(item.get("score") or 0.0)))
    uses: dict[str, int] = {}
    for p in rec.proposals.values():
        for exp_id in p.get("used_experience") or []:
            uses[exp_id] = uses.get(exp_id, 0) + 1
    lines = ["## Experience used", ""]
    if not texts and not uses:
        return [*lines, f"none retrieved ({rec.start.get('method')} " + ("uses no bank" if rec.start.get("method") in ("act", "react", "inner") else "had nothing for this goal yet") + ")", ""]
    lines += [f"{len(rec.retrievals)} retrievals; a record counts as used when a proposal relied on it.", "",
              "| experience | kind | best retrieval score | used by proposals | text |", "|---|---|---|---|---|"]
    for exp_id in sorted(texts, key=lambda i: (-uses.get(i, 0), i)):
        kind, text, score = texts[exp_id]
        lines.append(f"| {exp_id} | {kind} | {score:.2f} | {uses.get(exp_id, 0)} | {_md(text)} |")
    return [*lines, ""]


def _memory(rec: TrialRecord) -> list[str]:
    if not rec.memory:
        return ["## What the trial changed in the bank", "", "nothing (no bank, or nothing to learn)", ""]
    lines = ["## What the trial changed in the bank", "", "| op | experience | score change | reason |", "|---|---|---|---|"]
    lines += [f"| {m.get('op')} | {m.get('experience_id')} | {_f(m.get('delta'))} | {_md(m.get('reason') or '')} |" for m in rec.memory]
    return [*lines, ""]
