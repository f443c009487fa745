"""A fleet on the two-node cluster: a lab's worker killed mid-run, and the shared bank after it."""

from __future__ import annotations

import os
import signal

import duckdb

from labconsole.experiments.fleet import FleetConfig, run_fleet

TRIALS = 3


def test_the_shared_bank_has_every_labs_committed_trials_after_a_kill(ray_cluster, tmp_path):
    cfg = FleetConfig(labs=3, trials=TRIALS, lab="chemistry")
    killed = []

    def kill_lab_2_after_its_first_trial(event):
        if event.key == "lab-2" and not killed:
            killed.append(event.pid)
            os.kill(event.pid, signal.SIGKILL)

    seen = []
    memory = str(tmp_path / "fleet.duckdb")
    run = run_fleet(cfg, cluster=ray_cluster.address, memory=memory, workdir=str(tmp_path / "work"),
                    on_row=lambda e: (seen.append((e.key, e.index)), kill_lab_2_after_its_first_trial(e)))
    assert killed and not run.failed
    # Every lab's trials arrive once each, the killed lab's included.
    assert sorted(seen) == sorted((f"lab-{i}", n) for i in (1, 2, 3) for n in range(1, TRIALS + 1))
    with duckdb.connect(memory, read_only=True) as con:
        finished = con.execute("SELECT lab_id, count(*) FROM trials WHERE ended_at IS NOT NULL GROUP BY ALL ORDER BY ALL").fetchall()
        clock = con.execute("SELECT value FROM bank_meta WHERE key = 'trial_clock'").fetchone()[0]
        record_labs = {r[0] for r in con.execute("SELECT DISTINCT condition->>'lab_id' FROM experiences").fetchall()}
    # Each lab's committed trials are in the one bank, once: finished rows, and one maintain each
    # (the bank's trial clock counts maintains). A trial cut short by the kill stays unfinished.
    assert finished == [(f"lab-{i}", TRIALS) for i in (1, 2, 3)]
    assert int(clock) == 3 * TRIALS
    # Every record is conditioned on the lab whose trial it came from.
    assert record_labs <= {"lab-1", "lab-2", "lab-3"}


def test_a_fleet_run_again_on_its_bank_goes_on_after_each_labs_last_committed_trial(tmp_path):
    memory = str(tmp_path / "fleet.duckdb")
    first = run_fleet(FleetConfig(labs=2, trials=1, lab="chemistry"), memory=memory, workdir=str(tmp_path / "a"))
    again = run_fleet(FleetConfig(labs=2, trials=2, lab="chemistry"), memory=memory, workdir=str(tmp_path / "b"))
    assert not first.failed and not again.failed
    # Trial 1 of each lab comes back as committed; only trial 2 ran.
    assert {lab: [r["trial"] for r in rows] for lab, rows in again.rows.items()} == {"lab-1": [1, 2], "lab-2": [1, 2]}
    assert again.rows["lab-1"][0] == first.rows["lab-1"][0]
    with duckdb.connect(memory, read_only=True) as con:
        assert con.execute("SELECT count(*) FROM trials WHERE ended_at IS NOT NULL").fetchone()[0] == 4
