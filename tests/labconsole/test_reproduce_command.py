"""``labconsole reproduce`` on a few trials: a test of the command (its files), not its figures."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from labconsole.cli import main


@pytest.fixture(scope="module")
def pour_run(tmp_path_factory) -> tuple[Path, str]:
    """One real one-trial pour reproduction: (its out folder, what it wrote on stderr). The
    report's test and the merge's test both read it (a run costs three trials)."""
    out, err = tmp_path_factory.mktemp("reproduce") / "results", io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["reproduce", "--out", str(out), "--quick", "--max-trials", "1", "--only", "pour"])
    assert rc == 0, err.getvalue()[-2000:]
    return out, err.getvalue()


def test_reproduce_writes_the_report_its_plots_and_the_rows(pour_run):
    out, err = pour_run
    doc = json.loads((out / "results.json").read_text())
    rows = doc["rows"]
    assert {r["method"] for r in rows} == {"inner", "adaptive_pd", "labevolver"} and all(r["experiment"] == "pour" for r in rows)
    assert all(r["trace"] and r["trace"][-1][1] > 0 for r in rows), "every pour leaves a trace of mass against time"
    report = (out / "report.md").read_text()
    assert doc["commit"] in report and "labconsole reproduce --out" in report
    assert "| pour | fixed PD 0.500 g / 21.0 s" in report  # the paper's figure beside ours
    assert (out / "pour_traces.png").stat().st_size > 5000
    assert "wrote" in err


def test_reproduce_refuses_an_unknown_experiment(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--only", "pour,titration"]) == 2
    assert "unknown experiment titration" in capsys.readouterr().err


def test_the_ph_stream_runs_only_the_experiments_asked_for(tmp_path, monkeypatch):
    # The stream's own logic, with its trials stubbed out: which experiments it yields.
    from labconsole.experiments import reproduce as rp

    class _Session:
        bank = None

        def close(self):
            pass

    monkeypatch.setattr(rp, "_session", lambda cfg, memory, **kw: _Session())
    monkeypatch.setattr(rp, "run_one", lambda session, goal, method, seed, **kw: {"task": goal.task, "method": method, "seed": seed})
    monkeypatch.setattr(rp, "_snapshot", lambda session, workdir, name: tmp_path / f"{name}.duckdb")
    monkeypatch.setattr(rp, "_phec_conditions", lambda cfg, workdir, bank, start, **kw: iter([(start, {"experiment": "phec"})]))

    def experiments(only):
        cfg = rp.ReproduceConfig(out=str(tmp_path), quick=True, only=only)
        return [row["experiment"] for _, row in rp.stream_ph(tmp_path, cfg.to_dict(), "labevolver")]

    assert set(experiments(("ph", "ph_transfer"))) == {"ph", "ph_transfer"}
    assert set(experiments(("ph", "phec"))) == {"ph", "phec"}
    assert set(experiments(("ph",))) == {"ph"}


def test_merge_folds_runs_done_apart_into_one_report(pour_run, tmp_path, capsys):
    # Two real one-trial runs of different experiments, merged: one report with both, each
    # part's command and commit named, and a file that is not a results.json refused.
    (a, _), b, out = pour_run, tmp_path / "b", tmp_path / "merged"
    assert main(["reproduce", "--out", str(b), "--max-trials", "1", "--only", "memory"]) == 0
    assert main(["reproduce", "--out", str(out), "--merge", str(a / "results.json"), str(b / "results.json")]) == 0
    doc = json.loads((out / "results.json").read_text())
    assert {r["experiment"] for r in doc["rows"]} == {"pour", "memory"}
    assert len(doc["parts"]) == 2 and set(doc["summary"]) == {"pour", "memory"}
    report = (out / "report.md").read_text()
    assert "Merged from these runs" in report and "--only pour" in report and "--only memory" in report
    assert "## Memory after a mixed stream" in report and "success by task" in report
    (tmp_path / "junk.json").write_text("[1, 2]")
    assert main(["reproduce", "--out", str(out), "--merge", str(tmp_path / "junk.json")]) == 2
    assert "not a reproduce results.json" in capsys.readouterr().err
