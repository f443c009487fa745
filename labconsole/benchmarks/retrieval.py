"""Retrieval latency of the experience bank at N records.

Fills a fresh file-backed bank with N synthetic but realistic records (four tasks, three
kinds, conditions drawn like the lab's: initial pH, targets, reagents, liquids, lab ids),
written in one Arrow batch, then times top-K queries the way the trial loop issues them
(`ExperienceBank.retrieve`, retrievals row logged). The same queries without logging and a
few through the pure-SQL ranking (`retrieve_sql`) are timed beside it for comparison.
"""

from __future__ import annotations

import argparse
import random
import statistics
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported where used: `labconsole bench` lists every benchmark at start-up
    from memory import Experience

NAME = "retrieval"
HELP = "p50/p99 latency of a top-K experience query at N records (default 10k and 100k)"

_LIQUIDS = ("water", "olive oil", "glycerol", "ethanol")
_REAGENTS = ("HCl", "NaOH", "acetic acid")
_SAFETY = (
    ("physical", "overflow", "do not pour more than the beaker's free volume"),
    ("procedural", "unstirred_measure", "stir for 30 s before reading the pH"),
    ("procedural", "probe_while_holding", "place the tube before grasping the pH probe"),
    ("physical", "reagent_low", "check reagent stock before a large dose"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--records", type=int, nargs="+", default=[10_000, 100_000],
                        help="bank sizes to measure (default: 10000 100000)")
    parser.add_argument("--queries", type=int, default=300, help="timed queries per size (default 300)")
    parser.add_argument("--sql-queries", type=int, default=20,
                        help="queries timed through the pure-SQL ranking (0 skips; default 20)")
    parser.add_argument("--k", type=int, default=5, help="top-K per kind (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the synthetic bank")


def synthetic_record(rng: random.Random, i: int) -> Experience:
    """One plausible experience record (deterministic given `rng`)."""
    from memory import Experience

    task = rng.choice(("ph", "ph", "pour", "ec", "dilute"))
    kind = rng.choice(("skill", "strategy", "safety"))
    lab = f"lab-{rng.randint(1, 8)}"
    trial = f"{task}-s{rng.randint(1, 500)}-{i:06x}"
    if task == "ph":
        init, target, reagent = round(rng.uniform(3.0, 10.0), 2), rng.choice((4.0, 5.0, 6.0, 8.0, 9.0)), rng.choice(_REAGENTS)
        cond = {"task": task, "initial_ph": init, "target_ph": target, "reagent": reagent, "lab_id": lab}
        goal = f"bring the beaker to pH {target} ± 0.2"
        dose = round(abs(init - target) * rng.uniform(2.0, 6.0), 1)
        payload = {"first_dose_g": dose, "g_per_ph": round(dose / max(abs(init - target), 0.1), 2)}
        text = f"initial pH {init} -> first add ~{dose} g {reagent}, then re-measure"
    elif task == "pour":
        liquid, grams = rng.choice(_LIQUIDS), rng.choice((5.0, 10.0, 20.0, 50.0))
        cond = {"task": task, "liquid": liquid, "target_g": grams, "lab_id": lab}
        goal = f"pour {grams} g of {liquid}"
        payload = {"kp": round(rng.uniform(0.2, 2.0), 3), "tilt_deg": round(rng.uniform(20, 70), 1),
                   "stop_early_g": round(rng.uniform(0.1, 2.0), 2)}
        text = f"pour {liquid}: kp {payload['kp']}, stop {payload['stop_early_g']} g early"
    else:
        ec = rng.choice((200.0, 300.0, 500.0, 1000.0))
        cond = {"task": task, "target_ec_us_cm": ec, "initial_ec_us_cm": round(rng.uniform(50, 1500), 0),
                "reagent": "NaCl", "lab_id": lab}
        goal = f"EC {ec} ± 30 uS/cm"
        payload = {"g_per_100_us_cm": round(rng.uniform(0.01, 0.2), 3)}
        text = f"EC: add {payload['g_per_100_us_cm']} g NaCl per 100 uS/cm, stir, re-read"
    if kind == "safety":
        layer, code, rule = rng.choice(_SAFETY)
        payload = {"layer": layer, "code": code}
        text = rule
    return Experience(kind=kind, task=task, condition=cond, payload=payload, text=text, goal_text=goal,
                      trial_id=trial, step_first=rng.randint(0, 20), step_last=rng.randint(21, 40),
                      score=round(rng.uniform(0.1, 3.0), 3), reinforcements=rng.randint(0, 4))


def _query(rng: random.Random) -> tuple[str, str, dict[str, Any]]:
    target = rng.choice((4.0, 5.0, 6.0, 8.0))
    feats = {"initial_ph": round(rng.uniform(3.0, 10.0), 2), "target_ph": target,
             "reagent": rng.choice(_REAGENTS), "lab_id": f"lab-{rng.randint(1, 8)}"}
    return "ph", f"bring the beaker to pH {target} ± 0.2", feats


def _percentiles(samples_s: list[float]) -> dict[str, float]:
    ms = sorted(s * 1000.0 for s in samples_s)
    pick = lambda q: ms[min(len(ms) - 1, int(round(q * (len(ms) - 1))))]  # noqa: E731
    return {"p50_ms": round(pick(0.50), 3), "p99_ms": round(pick(0.99), 3),
            "mean_ms": round(statistics.fmean(ms), 3), "n": len(ms)}


def measure(n: int, queries: int, sql_queries: int, k: int, seed: int, workdir: Path) -> dict[str, Any]:
    """Fill a bank with `n` records and time queries; returns the figures for that size."""
    rng = random.Random(seed)
    records = [synthetic_record(rng, i) for i in range(n)]
    from memory import ExperienceBank

    bank = ExperienceBank(workdir / f"bench-{n}.duckdb", max_records=None)
    try:
        t0 = time.perf_counter()
        bank.add_many(records, reason="benchmark fill")
        fill_s = time.perf_counter() - t0
        qs = [_query(rng) for _ in range(queries)]
        # The first query loads the in-process index from the table (as a reopened bank would).
        t0 = time.perf_counter()
        bank.retrieve(*qs[0], k=k, log=False)
        first_query_s = time.perf_counter() - t0
        for task, goal, feats in qs[:10]:  # warm caches (embedding n-grams, DuckDB plans)
            bank.retrieve(task, goal, feats, k=k, log=False)
        logged, unlogged, sql = [], [], []
        for task, goal, feats in qs:
            t = time.perf_counter()
            bank.retrieve(task, goal, feats, k=k, trial_id="bench")
            logged.append(time.perf_counter() - t)
            t = time.perf_counter()
            bank.retrieve(task, goal, feats, k=k, log=False)
            unlogged.append(time.perf_counter() - t)
        for task, goal, feats in qs[:sql_queries]:
            t = time.perf_counter()
            bank.retrieve_sql(task, goal, feats, k=k)
            sql.append(time.perf_counter() - t)
        out: dict[str, Any] = {
            "records": n,
            "fill_s": round(fill_s, 3),
            "first_query_s": round(first_query_s, 3),
            "k_per_kind": k,
            "retrieve": _percentiles(logged),
            "retrieve_unlogged": _percentiles(unlogged),
        }
        if sql:
            out["retrieve_sql"] = _percentiles(sql)
    finally:
        bank.close()
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="labconsole-bench-retrieval-") as tmp:
        sizes = [measure(n, args.queries, args.sql_queries, args.k, args.seed, Path(tmp)) for n in args.records]
    return {"benchmark": NAME, "target": {"records": 100_000, "p50_ms": 5.0, "p99_ms": 20.0}, "sizes": sizes}
