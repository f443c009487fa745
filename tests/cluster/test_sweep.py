"""Sweeps through the executor: the same rows locally and on a two-node Ray cluster, a worker
killed mid-stream, a stream that keeps failing, and resuming from the last committed trial."""

from __future__ import annotations

import json
import os
import signal

import pytest

from labconsole.cluster import open_executor
from labconsole.experiments.streams import StreamUnit
from labconsole.experiments.streams import ROWS, run_stream
from labconsole.experiments.continual import EvolveConfig

TRIALS = 3
#: Fields that differ between two runs of the same stream: the clock, and ids drawn at random.
VOLATILE = ("wall_time_s", "trial_id")


def streams() -> list[StreamUnit]:
    return [StreamUnit(f"{m}-s{s}", EvolveConfig.for_task("ph", trials=TRIALS, seed=s, method=m, lab="chemistry", new_bottle_every=2), tags={"method": m})
            for m in ("labevolver", "inner") for s in (1, 2)]


def stable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory) -> dict[str, list[dict]]:
    with open_executor("local", workdir=tmp_path_factory.mktemp("local")) as ex:
        results = ex.run(streams())
    assert all(r.ok for r in results), [r.error for r in results]
    return {r.key: stable(r.rows) for r in results}


def test_sweep_on_two_nodes_gives_the_rows_of_the_local_run(ray_cluster, local_rows, tmp_path):
    broken = StreamUnit("broken", EvolveConfig.for_task("pour", trials=2, lab="chemistry"))
    seen = []
    with open_executor(ray_cluster.address, workdir=tmp_path, retries=1) as ex:
        assert ex.describe()["nodes"] == 2
        results = ex.run([*streams(), broken], on_row=seen.append)
    by_key = {r.key: r for r in results}
    assert {k: stable(by_key[k].rows) for k in local_rows} == local_rows
    assert len({e.node for e in seen}) == 2, "both nodes ran streams"
    assert sorted((e.key, e.index) for e in seen) == sorted((k, n) for k in local_rows for n in range(1, TRIALS + 1))
    # A stream that keeps failing is reported with its error after its retries; the rest finish.
    assert by_key["broken"].status == "failed" and by_key["broken"].attempts == 2
    assert "ph and phec tasks" in by_key["broken"].error


def test_a_worker_killed_mid_stream_is_retried_and_every_row_arrives_once(ray_cluster, local_rows, tmp_path):
    victim = "labevolver-s1"
    killed = []

    def kill_after_first_row(event):
        if event.key == victim and not killed:
            killed.append(event.pid)
            os.kill(event.pid, signal.SIGKILL)

    seen = []
    with open_executor(ray_cluster.address, workdir=tmp_path, retries=2) as ex:
        results = ex.run(streams(), on_row=lambda e: (seen.append((e.key, e.index)), kill_after_first_row(e)))
    by_key = {r.key: r for r in results}
    assert killed and by_key[victim].attempts == 2
    assert all(r.ok for r in results), [r.error for r in results]
    assert sorted(seen) == sorted(set(seen)) and len(seen) == 4 * TRIALS
    assert {k: stable(by_key[k].rows) for k in local_rows} == local_rows
    # The resumed stream's log holds each trial once.
    log = [json.loads(line)["trial"] for line in (tmp_path / victim / ROWS).read_text().splitlines()]
    assert log == list(range(1, TRIALS + 1))


def test_a_stream_resumes_after_its_last_committed_trial(local_rows, tmp_path):
    unit = streams()[0]
    first = run_stream(unit.config, tmp_path)
    next(first)
    first.close()  # the worker is gone after trial 1 committed
    with open(tmp_path / ROWS, "a") as f:
        f.write(json.dumps({"trial": 2, "torn": True}) + "\n")  # a row written, never committed
    rows = [row for _, row in run_stream(unit.config, tmp_path)]
    assert stable([{**r, "method": "labevolver"} for r in rows]) == local_rows[unit.key]
    assert [json.loads(line)["trial"] for line in (tmp_path / ROWS).read_text().splitlines()] == [1, 2, 3]
