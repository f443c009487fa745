"""The reproduction report's pH-EC figure gives every trajectory its own colour and keeps its
legend off the data; the report names the commit it ran at even when run outside the checkout."""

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
