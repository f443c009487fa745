"""Fleet learning: N labs with different hidden profiles learn at once into one experience bank.

Each lab is a continual stream (``labconsole.experiments.continual``) of its own lab id and
profile seed; all of them retrieve from, and maintain into, one shared bank through its single
writer (``labconsole.cluster.shared_bank``). What the Strategist extracts carries the lab in its
condition (``lab_id``): a skill record (a bottle's strength) stays that lab's, and retrieval
ranks a lab's own records first; strategy and safety records transfer between labs.

``--cluster local`` runs the labs in this process, one trial of each in turn (deterministic);
on Ray each lab is a unit of the executor and the writer an actor. A lab whose worker was lost
resumes after its last committed trial (the writer keeps each lab's rows).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterator

from labconsole.experiments.continual import EvolveConfig, iter_evolution, open_lab


@dataclass(kw_only=True)
class FleetConfig(EvolveConfig):
    """N labs (``lab-<first_lab>`` ... with profile seed = the lab's number), T trials each:
    the continual run it extends, once per lab (its ``lab_id`` and ``profile_seed`` are the
    lab's; its bank is the fleet's shared one)."""

    labs: int = 3
    first_lab: int = 1
    trials: int = 10
    lab: str = "chemistry"

    def lab_configs(self) -> list[EvolveConfig]:
        """Each lab's continual run; with lab conditions met in turn, lab k starts at turn k, so
        every condition is met first by one lab and then by the others."""
        return [EvolveConfig.of(self, lab_id=f"lab-{i}", profile_seed=i, memory=None, turn_offset=i - self.first_lab)
                for i in range(self.first_lab, self.first_lab + self.labs)]


def _ask(writer: Any, method: str, *args: Any) -> Any:
    fn = getattr(writer, method)
    if hasattr(fn, "remote"):
        import ray

        return ray.get(fn.remote(*args))
    return fn(*args)


def run_fleet_lab(cfg: EvolveConfig, writer: Any, cassette: Any = None) -> Iterator[tuple[int, dict[str, Any]]]:
    """One lab of the fleet, resuming after its last committed trial; yields ``(trial, row)``.
    ``cassette``: the lab's cassette track (its model requests recorded or replayed)."""
    from labconsole.cluster.shared_bank import ActorBank

    state = _ask(writer, "resume", cfg.lab_id, cfg.seed)
    rows = {int(n): r for n, r in state["rows"].items()}
    for n in sorted(rows):
        yield n, rows[n]
    k = len(rows)
    nxt = cfg.first_trial + k
    orphans = {int(n): o for n, o in state["orphans"].items()}
    while nxt in orphans and k < cfg.trials:
        # Its maintain reached the bank, its row did not: the trial counts once, as it ran.
        o = orphans[nxt]
        row = {"trial": nxt, "trial_id": o["trial_id"], "success": o["success"], "additions": o.get("additions"),
               "gate_intercepts": o.get("gate_intercepts"), "lab_time_s": o.get("lab_time_s"), "lab_id": cfg.lab_id, "recovered": True}
        _ask(writer, "commit_row", cfg.lab_id, nxt, row)
        yield nxt, row
        k, nxt = k + 1, nxt + 1
    if k >= cfg.trials:
        return
    run_cfg = replace(cfg, first_trial=nxt, trials=cfg.trials - k, memory=None)
    lab, _ = open_lab(run_cfg)
    bank = ActorBank(writer)
    try:
        if k and cfg.new_bottle_every:
            lab.profile.new_bottle_every = cfg.new_bottle_every
            lab.start_trial(nxt - 1) if hasattr(lab, "start_trial") else lab.profile.on_trial(nxt - 1)
        for row in iter_evolution(run_cfg, lab=lab, bank=bank, cassette=cassette):
            d = {**row.to_dict(), "lab_id": cfg.lab_id}
            bank.close()  # pending step rows reach the bank before the trial commits
            _ask(writer, "commit_row", cfg.lab_id, d["trial"], d)
            yield d["trial"], d
    finally:
        bank.close()
        lab.close()


@dataclass
class FleetLabUnit:
    """One lab of a fleet as a unit of the executor (the writer's actor handle travels with it)."""

    key: str
    config: EvolveConfig
    writer: Any

    @property
    def total(self) -> int:
        return self.config.trials

    def run(self, workdir: Path) -> Iterator[tuple[int, dict[str, Any]]]:
        yield from run_fleet_lab(self.config, self.writer)


@dataclass
class FleetRun:
    config: FleetConfig
    rows: dict[str, list[dict[str, Any]]]  # lab id -> curve
    failed: dict[str, str]
    bank: dict[str, Any]
    writer: dict[str, Any]
    cluster: dict[str, Any]
    wall_s: float
    memory: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self, window: int = 5, curves: bool = False) -> dict[str, Any]:
        labs = {}
        for lab_id, rows in self.rows.items():
            labs[lab_id] = {"trials": len(rows), "first": means(rows[:window]), "last": means(rows[-window:]),
                            "recovered": sum(1 for r in rows if r.get("recovered"))}
            if curves:
                labs[lab_id]["curve"] = rows
        out = {"labs": labs, "bank": self.bank, "writer": self.writer, "cluster": self.cluster, "wall_s": round(self.wall_s, 2),
               "memory": self.memory, "window": window, **self.extra}
        if self.failed:
            out["failed"] = self.failed
        return out


def means(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Means of success, additions, gate intercepts, lab time and |first-dose error| over ``rows``."""
    out: dict[str, Any] = {"trials": len(rows)}
    for key in ("success", "additions", "gate_intercepts", "lab_time_s"):
        xs = [float(r[key]) for r in rows if r.get(key) is not None]
        out[key] = round(statistics.fmean(xs), 3) if xs else None
    errs = [abs(float(r["first_dose_error_ph"])) for r in rows if r.get("first_dose_error_ph") is not None]
    out["first_dose_abs_error_ph"] = round(statistics.fmean(errs), 3) if errs else None
    return out


#: What the shared bank holds, and what crossed between labs (UPVOTEs of a record whose
#: condition names another lab than the trial that used it), by kind.
BANK_SQL = {
    "records": "SELECT kind, condition->>'lab_id' AS lab_id, count(*) AS n FROM experiences GROUP BY ALL ORDER BY ALL",
    "upvotes": ("SELECT e.after->>'kind' AS kind, (e.after->'condition'->>'lab_id') = t.lab_id AS same_lab, count(*) AS n "
                "FROM experience_events e JOIN trials t USING (trial_id) WHERE e.op = 'UPVOTE' GROUP BY ALL ORDER BY ALL"),
    "trials": "SELECT lab_id, count(*) AS started, count(ended_at) AS finished FROM trials GROUP BY ALL ORDER BY ALL",
}


def bank_summary(writer: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, query in BANK_SQL.items():
        cols, rows = _ask(writer, "call", "sql", (query,), {})
        out[name] = [dict(zip(cols, r)) for r in rows]
    return out


def run_fleet(cfg: FleetConfig, *, cluster: str = "local", memory: str | None = None, workdir: str | None = None,
              progress: bool = False, on_row: Any = None, retries: int = 2, cassette: Any = None) -> FleetRun:
    """Run the fleet; ``memory`` is the shared bank file (default: one in the work folder).

    ``cassette`` (``agents.policies.cassette.Cassette``, local only): every lab's model requests
    in a track of its own (the lab id). On Ray the labs' trials interleave in the shared bank in
    an order no two runs share, so a replay could not send the recorded requests.
    """
    if cassette is not None and cluster != "local":
        raise ValueError("a fleet records or replays its model requests on the local executor only (--cluster local): on Ray the labs "
                         "reach the shared bank in a different order every run, so the requests would differ")
    from labconsole.cluster import open_executor
    from labconsole.cluster.shared_bank import BankWriter

    t0 = time.perf_counter()
    with open_executor(cluster, workdir=workdir, retries=retries) as ex:
        path = memory or str(ex.workdir / "fleet.duckdb")
        labs = cfg.lab_configs()
        if ex.name == "local":
            writer = BankWriter(path, max_records=cfg.max_records, forgetting=cfg.forgetting)
            try:
                rows, failed = _round_robin(labs, writer, on_row, cassette)
                bank, stats = bank_summary(writer), writer.writer_stats()
            finally:
                writer.close()
        else:
            import ray

            writer = ray.remote(BankWriter).options(num_cpus=0, **_near_driver()).remote(path, cfg.max_records, cfg.forgetting)
            try:
                results = ex.run([FleetLabUnit(c.lab_id, c, writer) for c in labs], on_row=on_row, progress=progress)
                rows = {r.key: r.rows for r in results}
                failed = {r.key: r.error or "failed" for r in results if not r.ok}
                bank, stats = bank_summary(writer), ray.get(writer.writer_stats.remote())
            finally:
                ray.get(writer.close.remote())
                ray.kill(writer)
        info = ex.describe()
    return FleetRun(cfg, rows, failed, bank, stats, info, time.perf_counter() - t0, path)


def _round_robin(labs: list[EvolveConfig], writer: Any, on_row: Any, cassette: Any = None) -> tuple[dict[str, list[dict[str, Any]]], dict[str, str]]:
    """The labs in this process, one trial of each in turn (each lab's model requests in the
    cassette track named after it)."""
    from labconsole.cluster.executor import RowEvent

    streams = {c.lab_id: run_fleet_lab(c, writer, cassette.track(c.lab_id) if cassette is not None else None) for c in labs}
    rows: dict[str, list[dict[str, Any]]] = {k: [] for k in streams}
    failed: dict[str, str] = {}
    while streams:
        for lab_id in list(streams):
            try:
                n, row = next(streams[lab_id])
            except StopIteration:
                del streams[lab_id]
                continue
            except Exception as exc:  # one lab failing does not stop the fleet
                failed[lab_id] = f"{type(exc).__name__}: {exc}"
                del streams[lab_id]
                continue
            rows[lab_id].append(row)
            if on_row is not None:
                on_row(RowEvent(lab_id, n, row))
    return rows, failed


def _near_driver() -> dict[str, Any]:
    """Place the writer on the driver's node when the driver is one (its file is then local)."""
    import ray

    try:
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        node = ray.get_runtime_context().get_node_id()
        return {"scheduling_strategy": NodeAffinitySchedulingStrategy(node_id=node, soft=True)} if node else {}
    except Exception:  # Ray Client: the driver is no node of the cluster
        return {}


# --------------------------------------------------------------------------- first meetings


def first_meetings(rows: dict[str, list[dict[str, Any]]]) -> dict[tuple[str, str], dict[str, Any]]:
    """Each lab's first trial under each lab condition (``variant``), by (lab id, condition),
    with the round it came in (its trial number)."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for lab_id, curve in rows.items():
        for r in curve:
            key = (lab_id, str(r.get("variant") or ""))
            if key[1] and key not in out:
                out[key] = r
    return out


def compare_alone(fleet: FleetRun, alone: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """A lab's first meeting with a condition in the fleet against the same lab alone (its own
    bank, the same trials): where another lab of the fleet met it earlier, the intercepts and the
    success of both. The fleet's figure is the share of the alone run's intercepts."""
    shared, own = first_meetings(fleet.rows), first_meetings(alone)
    pairs = []
    for (lab_id, cond), row in sorted(shared.items()):
        met_before = any(other != lab_id and r["trial"] < row["trial"] for (other, c), r in shared.items() if c == cond)
        base = own.get((lab_id, cond))
        if not met_before or base is None:
            continue
        pairs.append({"lab_id": lab_id, "variant": cond, "trial": row["trial"], "fleet_intercepts": row["gate_intercepts"], "alone_intercepts": base["gate_intercepts"],
                      "fleet_success": bool(row["success"]), "alone_success": bool(base["success"]), "fleet_recoveries": row.get("recoveries", []),
                      "alone_recoveries": base.get("recoveries", [])})
    fleet_i, alone_i = sum(p["fleet_intercepts"] for p in pairs), sum(p["alone_intercepts"] for p in pairs)
    return {"pairs": pairs, "fleet_intercepts": fleet_i, "alone_intercepts": alone_i,
            "intercept_share": round(fleet_i / alone_i, 3) if alone_i else None,
            "fleet_successes": sum(p["fleet_success"] for p in pairs), "alone_successes": sum(p["alone_success"] for p in pairs)}


def run_alone(cfg: FleetConfig, on_row: Any = None) -> dict[str, list[dict[str, Any]]]:
    """Each lab of the fleet on its own (its own bank in memory), the same trials."""
    from labconsole.cluster.executor import RowEvent

    out: dict[str, list[dict[str, Any]]] = {}
    for c in cfg.lab_configs():
        out[c.lab_id] = []
        for row in iter_evolution(replace(c, memory=None)):
            d = {**row.to_dict(), "lab_id": c.lab_id}
            out[c.lab_id].append(d)
            if on_row is not None:
                on_row(RowEvent(f"{c.lab_id} alone", d["trial"], d))
    return out
