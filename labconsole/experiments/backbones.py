"""The backbones of a reproduction: who operates a unit's trials, and the paper's Table 2.

A unit of ``labconsole reproduce`` is operated by a ``Backbone``: the planner, or a model (the
LLM policy's settings), with its Strategist and the unit's cassette track (``--llm-record``: each
unit records into its work folder, ``merge_cassettes`` joins the parts; ``--llm-replay``: each
unit replays its own track). ``reproduce --models NAME,...`` runs the pH experiment once more
per model (rows of experiment ``ph_backbone``, each naming its ``backbone``); ``summarise`` and
``markdown`` set those rows beside the planner's ``ph`` rows: success, additions, gate
intercepts, lab time, and what the model cost (tokens per trial, seconds per step, the model's
own seconds per step, parse failures per trial).
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

METHOD_NAMES = {"act": "Act", "react": "ReAct", "inner": "Inner-only", "labevolver": "LabEvolver"}


@dataclass
class Backbone:
    """Who operates one unit's trials (the planner, or a model with the LLM policy's settings),
    its Strategist, and the unit's cassette track (``--llm-record``/``--llm-replay``)."""

    name: str
    policy: str = "planner"
    llm: dict[str, Any] = field(default_factory=dict)
    max_steps: int = 120
    strategist: Any = None  # None: the deterministic Strategist
    cassette: Any = None  # agents.policies.cassette.Cassette of this unit, or None
    cassette_track: str = ""

    @property
    def track(self) -> Any:
        return self.cassette.track(self.cassette_track) if self.cassette is not None else None


@contextmanager
def unit_backbone(cfg: Any, workdir: Path, model: str | None = None) -> Iterator[Backbone]:
    """The unit's backbone while its trials run. At the end a recording is saved (also when the
    unit failed: what it asked is kept); a replay that ended must have asked for everything
    recorded (``CassetteMismatch`` otherwise: the unit fails and says where it diverged)."""
    b = backbone(cfg, workdir, model)
    try:
        yield b
    except BaseException:
        if b.cassette is not None and b.cassette.mode == "record":
            b.cassette.save()
        raise
    if b.cassette is not None:
        if b.cassette.mode == "record":
            b.cassette.save()
        else:
            b.track  # noqa: B018 - a unit that asked nothing must still be in the cassette
            b.cassette.check_played([b.cassette_track])


def backbone(cfg: Any, workdir: Path, model: str | None = None) -> Backbone:
    """The unit's Operator: ``model`` (one of ``--models``), else ``cfg.policy``; its cassette
    track is named after the unit (its work folder)."""
    from agents.evolution.llm_strategist import LLMStrategist
    from agents.policies.cassette import Cassette

    llm = cfg.models[model] if model is not None else (cfg.llm if cfg.policy == "llm" else {})
    name = model or (str(llm.get("model", "llm")) if llm else "planner")
    cassette = None
    if cfg.llm_record or cfg.llm_replay:
        workdir.mkdir(parents=True, exist_ok=True)
        cassette = Cassette.record(workdir / UNIT_CASSETTE, replace=True) if cfg.llm_record else Cassette.replay(str(cfg.llm_replay))
    b = Backbone(name, "llm" if llm else "planner", dict(llm), cfg.llm_max_steps if llm else 120, cassette=cassette, cassette_track=workdir.name)
    if cfg.strategist == "llm":
        endpoint = llm or cfg.llm
        b.strategist = LLMStrategist(**{k: v for k, v in endpoint.items() if k in ("base_url", "model", "api_key", "timeout_s")}, cassette=b.track)
    return b


#: Where a unit records its cassette track (merged into ``--llm-record FILE`` at the end).
UNIT_CASSETTE = "llm-cassette.json"
PLANNER = Backbone("planner")


def merge_cassettes(unit_dirs: list[Path], dst: Path) -> int:
    """The units' cassette tracks (each unit's folder) as one cassette file; requests merged."""
    from agents.policies.cassette import Cassette, load_track_file

    cassette = Cassette.record(dst, replace=True)  # the command refused an existing file at the start
    for d in unit_dirs:
        part = d / UNIT_CASSETTE
        if part.exists():
            cassette.add_tracks(load_track_file(part))
    cassette.save()
    return cassette.requests()


# --------------------------------------------------------------------------- the table


def _mean(xs: list[Any]) -> float | None:
    xs = [float(x) for x in xs if x is not None]
    return round(statistics.fmean(xs), 3) if xs else None


def _costs(row: dict[str, Any]) -> dict[str, Any]:
    return row.get("llm") or {}


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    steps = sum(int(r.get("steps") or 0) for r in rows)
    wall = sum(float(r.get("wall_time_s") or 0.0) for r in rows)
    model_s = sum(float(_costs(r).get("latency_s") or 0.0) for r in rows)
    return {
        "trials": len(rows), "success": sum(bool(r["success"]) for r in rows), "additions": _mean([r["additions"] for r in rows]),
        "gate_intercepts": _mean([r["gate_intercepts"] for r in rows]), "lab_time_s": _mean([r["lab_time_s"] for r in rows]),
        "steps": _mean([r.get("steps") for r in rows]),
        "tokens_per_trial": _mean([_costs(r).get("tokens", 0) for r in rows]),
        "prompt_tokens_per_trial": _mean([_costs(r).get("prompt_tokens", 0) for r in rows]),
        "requests_per_trial": _mean([_costs(r).get("requests", 0) for r in rows]),
        "parse_failures_per_trial": _mean([_costs(r).get("parse_failures", 0) for r in rows]),
        "refusals": sum(int(_costs(r).get("refusals") or 0) for r in rows),
        "max_prompt_tokens": max([int(_costs(r).get("max_prompt_tokens") or 0) for r in rows], default=0),
        "s_per_step": round(wall / steps, 3) if steps else None,
        "model_s_per_step": round(model_s / steps, 3) if steps else None,
    }


def summarise(by_experiment: dict[str, list[dict[str, Any]]]) -> dict[str, Any] | None:
    """backbone -> method -> figures, the planner's first; None when no model ran."""
    models = by_experiment.get("ph_backbone") or []
    if not models:
        return None
    groups: dict[str, dict[str, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for r in by_experiment.get("ph") or []:
        groups["planner"][r["method"]].append(r)
    for r in models:
        groups[str(r.get("backbone"))][r["method"]].append(r)
    return {b: {m: _stats(rs) for m, rs in sorted(ms.items(), key=lambda kv: list(METHOD_NAMES).index(kv[0]) if kv[0] in METHOD_NAMES else 9)}
            for b, ms in groups.items()}


def costs(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """What the models cost per experiment, backbone and method (rows that asked a model)."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        if r.get("llm"):
            groups[f"{r.get('experiment')} / {r.get('backbone')} / {r.get('method')}"].append(r)
    return {k: _stats(rs) for k, rs in groups.items()} or None


def costs_markdown(table: dict[str, Any] | None) -> list[str]:
    """The report's section of model costs (nothing when no trial asked a model)."""
    if not table:
        return []
    lines = ["## What the models cost", "", "| experiment / backbone / method | trials | requests / trial | tokens / trial | prompt tokens / trial | "
             "largest prompt | s / step | model s / step | parse failures / trial | refusals |", "|---|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {k} | {v['trials']} | {_f(v['requests_per_trial'], '{:.1f}')} | {_f(v['tokens_per_trial'], '{:.0f}')} | {_f(v['prompt_tokens_per_trial'], '{:.0f}')} | "
              f"{v['max_prompt_tokens']} | {_f(v['s_per_step'])} | {_f(v['model_s_per_step'])} | {_f(v['parse_failures_per_trial'])} | {v['refusals']} |" for k, v in table.items()]
    return lines + ["", "Per trial, from each trial's own `llm` events (`results.json` rows carry them; the bank's `model_costs` view too).", ""]


def _f(x: Any, fmt: str = "{:.2f}") -> str:
    return "-" if x is None else fmt.format(x)


def markdown(summary: dict[str, Any] | None, endpoints: dict[str, Any] | None = None) -> list[str]:
    """The backbone table's section of report.md (nothing when no model ran)."""
    if not summary:
        return []
    lines = ["## pH 5 per backbone (the paper's Table 2)", "",
             "| backbone | method | trials | success | additions | gate intercepts | lab time (min) | steps | tokens / trial | s / step | model s / step | parse failures / trial |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for backbone, methods in summary.items():
        for m, v in methods.items():
            lines.append(f"| {backbone} | {METHOD_NAMES.get(m, m)} | {v['trials']} | {v['success']}/{v['trials']} | {_f(v['additions'])} | "
                         f"{_f(v['gate_intercepts'])} | {_f(v['lab_time_s'] and v['lab_time_s'] / 60)} | {_f(v['steps'], '{:.1f}')} | "
                         f"{_f(v['tokens_per_trial'], '{:.0f}')} | {_f(v['s_per_step'])} | {_f(v['model_s_per_step'])} | {_f(v['parse_failures_per_trial'])} |")
    lines += ["", "Every backbone meets the same lab, seeds and gate; `planner` is the offline planner (no model). Tokens are the "
              "endpoint's own counts where it reports usage (counted otherwise); s / step is the trial's wall time per Operator "
              "step, model s / step the model's latency alone (this machine's load included). A parse failure is a reply refused before "
              "the gate: by the strict parser, or by the gate's interface layer (an unknown object, a string for a number); each re-ask "
              "is another request."]
    if endpoints:
        lines += ["", "Endpoints: " + "; ".join(f"`{n}`: model `{e.get('model')}`" + (f", served locally ({e['local']})" if e.get("local") else f" at {e.get('base_url')}")
                                                 + f", {e.get('mode')} mode, context {e.get('context_tokens')}" for n, e in endpoints.items())]
    return lines + [""]
