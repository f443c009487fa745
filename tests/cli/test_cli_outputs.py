"""Issue 25: every file a command writes goes through labconsole/outputs.py: never onto an input,
never through a symlink, never over an existing file without --force, whole or not at all.
Refusals come before any trial, game or experiment runs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from cli_testkit import no_traceback

EVOLVE = ("evolve", "--lab", "chemistry", "--trials", "1", "--quiet")
OUTSIDE = "a file outside the folder asked for\n"


def _outside(tmp_path: Path) -> Path:
    other = tmp_path / "elsewhere"
    other.mkdir(exist_ok=True)
    target = other / "precious.txt"
    target.write_text(OUTSIDE)
    return target


# ------------------------------------------------------------------ evolve --plot / --stream


def test_evolve_plot_through_a_symlink_is_refused_before_any_trial(labconsole, tmp_path):
    target = _outside(tmp_path)
    (tmp_path / "curve.png").symlink_to(target)
    r = labconsole(*EVOLVE, "--plot", "curve.png", "--memory", "bank.duckdb")
    assert r.rc == 2 and "symbolic link" in r.err, r.err
    assert target.read_text() == OUTSIDE
    assert not (tmp_path / "bank.duckdb").exists(), "refused before any trial"


def test_evolve_plot_over_a_file_needs_force(labconsole, tmp_path):
    (tmp_path / "curve.png").write_text("an older plot")
    r = labconsole(*EVOLVE, "--plot", "curve.png")
    assert r.rc == 2 and "--force" in r.err, r.err
    assert (tmp_path / "curve.png").read_text() == "an older plot"
    r = labconsole(*EVOLVE, "--plot", "curve.png", "--force", timeout=240)
    no_traceback(r)
    assert r.rc == 0 and (tmp_path / "curve.png").read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".curve")] == [], "no staging folder left"


def test_evolve_plot_onto_the_bank_is_refused(labconsole, tmp_path):
    r = labconsole(*EVOLVE, "--memory", "bank.png", "--plot", "bank.png", "--force")
    assert r.rc == 2 and "also an input" in r.err, r.err


def test_evolve_stream_through_a_symlink_or_into_a_fifo_is_refused(labconsole, tmp_path):
    target = _outside(tmp_path)
    (tmp_path / "s.jsonl").symlink_to(target)
    r = labconsole(*EVOLVE, "--stream", "s.jsonl", timeout=60)
    assert r.rc == 2 and "symbolic link" in r.err, r.err
    assert target.read_text() == OUTSIDE
    os.mkfifo(tmp_path / "f.jsonl")
    r = labconsole(*EVOLVE, "--stream", "f.jsonl", timeout=60)  # a FIFO would block an open for writing
    assert r.rc == 2 and "not a regular file" in r.err, r.err


def test_open_append_refuses_a_link_made_after_the_check(tmp_path):
    # The check before the run and the open itself both refuse: O_NOFOLLOW on the open.
    from labconsole.outputs import OutputError, check_append, open_append

    path = tmp_path / "s.jsonl"
    check_append(path)
    path.symlink_to(_outside(tmp_path))
    with pytest.raises(OutputError, match="symbolic link"):
        open_append(path)


def test_a_plot_that_fails_half_way_leaves_nothing(tmp_path):
    from labconsole.commands.evolve import plot_curve
    from labconsole.experiments.continual import EvolutionRun, EvolveConfig, TrialRow

    class Broken(RuntimeError):
        pass

    def half_then_fail(fig, path, *a, **k):
        Path(path).write_bytes(b"\x89PNG half")
        raise Broken("disk full")

    import matplotlib.figure

    cfg = EvolveConfig.for_task("ph", trials=1)
    row = TrialRow(trial=1, trial_id="t1", seed=1, target_ph=5.0, initial_ph=7.0, success=True, additions=1, pours=1, gate_intercepts=0, lab_time_s=60.0,
                   wall_time_s=1.0, first_dose_error_ph=0.1, final_ph=5.0, retrieved=0, used=0, extracted=1, memory_changes=1, memory_size=1, stale_noted=False)
    run = EvolutionRun(cfg, "chemistry", [row], 1.0)
    original = matplotlib.figure.Figure.savefig
    matplotlib.figure.Figure.savefig = half_then_fail
    try:
        with pytest.raises(Broken):
            plot_curve(run, str(tmp_path / "curve.png"))
    finally:
        matplotlib.figure.Figure.savefig = original
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ alfworld --out / --plot


@pytest.mark.parametrize("sub", ["stream", "eval"])
def test_alfworld_out_through_a_symlink_or_over_a_file_is_refused_before_any_game(labconsole, tmp_path, sub):
    target = _outside(tmp_path)
    (tmp_path / "figures.json").symlink_to(target)
    r = labconsole("alfworld", sub, "--out", "figures.json", "--quiet")
    assert r.rc == 2 and "symbolic link" in r.err, r.err
    assert target.read_text() == OUTSIDE
    (tmp_path / "old.json").write_text("{}")
    r = labconsole("alfworld", sub, "--out", "old.json", "--quiet")
    assert r.rc == 2 and "--force" in r.err, r.err
    assert (tmp_path / "old.json").read_text() == "{}"


def test_alfworld_plot_onto_the_bank_is_refused(labconsole, tmp_path):
    r = labconsole("alfworld", "stream", "--memory", "alf.png", "--plot", "alf.png", "--force", "--quiet")
    assert r.rc == 2 and "also an input" in r.err, r.err


def test_a_rewritten_output_replaces_only_its_own_file(tmp_path):
    from labconsole.outputs import OutputError, RewrittenOutput

    out = RewrittenOutput(tmp_path / "f.json")
    out.write_text("1")
    out.write_text("2")  # its own file: replaced without --force
    assert (tmp_path / "f.json").read_text() == "2"
    (tmp_path / "f.json").unlink()
    (tmp_path / "f.json").symlink_to(_outside(tmp_path))
    with pytest.raises(OutputError, match="symbolic link"):
        out.write_text("3")
    assert (tmp_path / "elsewhere" / "precious.txt").read_text() == OUTSIDE


def test_bench_alfworld_merge_onto_its_own_input_is_refused(labconsole, tmp_path):
    (tmp_path / "a.json").write_text(json.dumps({"methods": {}}))
    r = labconsole("bench", "alfworld", "--merge", "a.json", "--out", "a.json", "--force")
    assert r.rc != 0 and "also an input" in r.err, r.err
    no_traceback(r)
    assert json.loads((tmp_path / "a.json").read_text()) == {"methods": {}}


# ------------------------------------------------------------------ reproduce --out


def test_reproduce_into_a_folder_with_a_report_needs_force(labconsole, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "report.md").write_text("last week's report")
    r = labconsole("reproduce", "--out", "out", "--max-trials", "1", "--only", "pour")
    assert r.rc == 2 and "--force" in r.err, r.err
    assert (tmp_path / "out" / "report.md").read_text() == "last week's report"
    assert not (tmp_path / "out" / "work").exists(), "refused before anything ran"


def test_reproduce_never_writes_through_links(labconsole, tmp_path):
    target = _outside(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "pour_traces.png").symlink_to(target)
    r = labconsole("reproduce", "--out", "out", "--force", "--max-trials", "1", "--only", "pour")
    assert r.rc == 2 and "symbolic link" in r.err, r.err
    (tmp_path / "linked").symlink_to(tmp_path / "elsewhere")
    r = labconsole("reproduce", "--out", "linked", "--max-trials", "1", "--only", "pour")
    assert r.rc == 2 and "symbolic link" in r.err, r.err
    assert target.read_text() == OUTSIDE


def test_reproduce_merge_onto_one_of_its_inputs_is_refused(labconsole, tmp_path):
    (tmp_path / "out").mkdir()
    results = tmp_path / "out" / "results.json"
    results.write_text(json.dumps({"rows": [], "config": {}}))
    r = labconsole("reproduce", "--out", "out", "--merge", "out/results.json", "--force")
    assert r.rc == 2 and "also an input" in r.err, r.err
    assert json.loads(results.read_text()) == {"rows": [], "config": {}}


# ------------------------------------------------------------------ the sweep file


def test_a_sweep_file_is_never_written_through_a_dangling_link(tmp_path):
    from labconsole.experiments.sweep_file import gather

    (tmp_path / "sweep.duckdb").symlink_to(tmp_path / "elsewhere.duckdb")
    with pytest.raises(FileExistsError):
        gather(tmp_path / "sweep.duckdb", [], [])
    assert not (tmp_path / "elsewhere.duckdb").exists()


def test_a_failed_gather_leaves_no_partial_sweep_file(tmp_path):
    from labconsole.experiments.sweep_file import gather

    class Unit:
        key = "s1"

    with pytest.raises(KeyError):
        gather(tmp_path / "sweep.duckdb", [Unit()], [])  # no result for the unit: fails half-way
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ run --record


def test_a_recording_is_never_written_through_a_link_not_even_with_force(tmp_path):
    # The finding (run --record ... --force followed a symlink; fixed in the writer with
    # 27d6d4c, covered here): --force replaces a regular file only; without it a link is kept and
    # the trial records beside it.
    from recordings import RecordingError
    from recordings.writer import create_recording_file

    target = _outside(tmp_path)
    link = tmp_path / "r.mcap"
    link.symlink_to(target)
    with pytest.raises(RecordingError, match="symbolic link"):
        create_recording_file(link, "replace")
    made, f = create_recording_file(link, "new_name")
    f.close()
    assert made.name == "r-2.mcap" and target.read_text() == OUTSIDE
    os.mkfifo(tmp_path / "p.mcap")
    with pytest.raises(RecordingError, match="not a regular file"):
        create_recording_file(tmp_path / "p.mcap", "replace")  # a FIFO: refused, never blocks
