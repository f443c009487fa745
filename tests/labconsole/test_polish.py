"""Issue 26's polish list outside the screens: the reproduction's pH-EC figure (its own colour per
trajectory, the legend off the data), its commit named from anywhere, the fleet bar's units, "1 addition"."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")


def _phec_rows() -> list[dict]:
    rows = []
    for condition in ("none", "partial", "full"):
        for target_ph, target_ec in ((6.0, 200.0), (6.0, 300.0), (9.0, 200.0), (9.0, 300.0)):
            readings = [{"t_lab": 60.0 * i, "ph": 7.1 - 0.2 * i, "ec_us_cm": 120.0 + 20 * i} for i in range(5)]
            rows.append({"experiment": "phec", "condition": condition, "goal": {"target_ph": target_ph, "target_ec_us_cm": target_ec}, "readings": readings})
    return rows


def test_every_ph_ec_trajectory_has_its_own_colour_and_the_legend_is_outside_the_axes(tmp_path, monkeypatch):
    import matplotlib.figure

    from labconsole.experiments import report

    figures = []
    real_savefig = matplotlib.figure.Figure.savefig

    def keep(fig, *a, **kw):
        figures.append(fig)
        return real_savefig(fig, *a, **kw)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    assert "phec_trajectories.png" in report.plots(_phec_rows(), tmp_path)
    fig = figures[-1]
    for ax in fig.axes:
        assert ax.get_legend() is None, "a legend inside an axes covers the data"
        colours = [tuple(line.get_color()) if not isinstance(line.get_color(), str) else line.get_color() for line in ax.get_lines()]
        assert len(set(colours)) == len(colours) == 12, colours
    assert fig.legends, "the figure has one legend, beside the axes"


def test_the_commit_is_found_from_anywhere(tmp_path, monkeypatch):
    from labconsole.experiments.reproduce import commit

    monkeypatch.chdir(tmp_path)  # not a git checkout
    assert commit() != "unknown"


def test_the_fleet_bar_counts_a_lab_done_when_its_trials_are(capsys):
    from labconsole.cluster.executor import RowEvent
    from labconsole.cluster.progress import ClusterProgress

    bar = ClusterProgress(6, 2, label="trials", rows_per_unit=3)
    for i in range(3):
        for lab in ("lab-1", "lab-2"):
            bar.row(RowEvent(lab, i, {}))
    assert bar.done == 2 and bar._info().startswith("units 2/2")
    bar.close()


def test_one_addition_is_one_addition_in_the_checkpoint_and_the_progress_line():
    import io

    from agents.goals import Goal
    from agents.loop.supervisor import Supervisor
    from agents.state import Addition, LabState
    from labconsole.progress import StderrProgress

    state = LabState(additions=[Addition("HCl", 0.47, 0.469)])
    summary = Supervisor(Goal(task="ph", target_ph=5.0)).checkpoint(state, 10, 0)["summary"]
    assert summary.startswith("step 10: 1 addition (0.470 g HCl)") and "1 additions" not in summary, summary
    out = io.StringIO()
    StderrProgress(out)({"type": "trial.end", "step": 10, "t_lab": 1.0, "data": {"trial_id": "t", "success": True, "additions": 1,
                                                                                  "gate_intercepts": 1, "lab_time_s": 1.0}})
    assert "1 addition, 1 gate intercept," in out.getvalue(), out.getvalue()
