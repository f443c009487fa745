"""``labconsole evolve`` and the two benchmarks, on the chemistry bench (a few seconds)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from labconsole.cli import main
from labconsole.experiments.continual import EvolveConfig, trial_goal, trial_sample
from sim.profile import LabProfile

CURVE_KEYS = {"trial", "trial_id", "success", "additions", "pours", "gate_intercepts", "lab_time_s", "memory_size", "first_dose_error_ph", "drift"}


@pytest.fixture(scope="module")
def evolved(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    tmp = tmp_path_factory.mktemp("evolve")
    argv = ["evolve", "--lab", "chemistry", "--trials", "3", "--seed", "5", "--json", "--quiet", "--memory", str(tmp / "bank.duckdb"),
            "--stream", str(tmp / "stream.jsonl"), "--plot", str(tmp / "curve.png"), "--window", "1"]
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(argv) == 0
    return json.loads(buf.getvalue()), tmp


def test_evolve_prints_one_curve_row_per_trial_and_a_summary(evolved) -> None:
    out, tmp = evolved
    assert out["lab"].startswith("chemistry bench")
    assert [r["trial"] for r in out["curve"]] == [1, 2, 3]
    assert CURVE_KEYS <= set(out["curve"][0])
    assert out["summary"]["window"] == 1 and {"additions", "lab_time_s", "success_rate"} <= set(out["summary"]["last"])
    assert out["curve"][-1]["memory_size"] > 0
    assert (tmp / "bank.duckdb").exists()
    assert Path(out["plot"].split(" ")[0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evolve_stream_replays_into_the_memory_growth_benchmark(evolved, capsys: pytest.CaptureFixture[str]) -> None:
    out, tmp = evolved
    lines = (tmp / "stream.jsonl").read_text().splitlines()
    assert len(lines) == 3
    assert main(["bench", "memory_growth", "--mode", "replay", "--stream", str(tmp / "stream.jsonl"), "--trials", "3", "--every", "1", "--json"]) == 0
    fig = json.loads(capsys.readouterr().out)
    assert fig["mode"] == "replay" and "replay" in fig["lab"]
    assert fig["store_everything"]["final_size"] == sum(r["extracted"] for r in out["curve"])
    # The replay of the forgetting run rebuilds exactly the bank that run left.
    assert fig["with_forgetting"]["final_size"] == out["curve"][-1]["memory_size"]
    assert fig["without_forgetting"]["final_size"] >= fig["with_forgetting"]["final_size"]


def test_bench_evolve_compares_methods_on_the_same_plan(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "evolve", "--lab", "chemistry", "--trials", "2", "--window", "1", "--methods", "labevolver,inner", "--quiet", "--json"]) == 0
    fig = json.loads(capsys.readouterr().out)
    assert set(fig["methods"]) == {"labevolver", "inner"}
    assert fig["methods"]["inner"]["memory_size"] == 0
    assert {"additions", "lab_time_change", "success_rate"} <= set(fig["labevolver_vs"]["inner"])


def test_trial_plan_depends_only_on_run_seed_and_trial_number() -> None:
    a, b = EvolveConfig.for_task(seed=3, method="labevolver"), EvolveConfig.for_task(seed=3, method="inner")
    base = LabProfile.generate("lab-1", 0).sample
    assert [trial_goal(a, n) for n in range(1, 9)] == [trial_goal(b, n) for n in range(1, 9)]
    assert [trial_sample(a, base, n) for n in range(1, 9)] == [trial_sample(b, base, n) for n in range(1, 9)]
    assert len({trial_goal(a, n).target_ph for n in range(1, 30)}) > 1
    assert len({trial_sample(a, base, n).na2hpo4_mm for n in range(1, 9)}) == 8


@pytest.mark.slow
def test_evolve_on_the_mujoco_bench_runs_two_trials(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evolve", "--lab", "mujoco", "--trials", "2", "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lab"].startswith("mujoco") and len(out["curve"]) == 2
