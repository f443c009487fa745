"""The figures of a trial report (matplotlib, no display): the instruments over lab time, and the
balance during each pour. Each quantity has its own colour, and legends sit beside the data,
never on it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: One colour per quantity and mark, kept apart (matplotlib's tab10).
COLOURS = {"ph": "tab:blue", "ec": "tab:orange", "balance": "tab:green", "settled": "black", "goal": "tab:red", "stop": "tab:purple"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _series(rec: Any, index: int) -> tuple[list[float], list[float]]:
    """Column ``index`` of the sensor rows over lab time; a gap (the probe out of the liquid)
    breaks the line instead of joining its ends."""
    xs, ys = [], []
    for row in rec.sensors:
        value = row[index]
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            xs.append(row[0])
            ys.append(float(value))
        elif ys and ys[-1] == ys[-1]:  # a NaN ends the segment
            xs.append(row[0])
            ys.append(float("nan"))
    return xs, ys


def plot_curves(rec: Any, path: Path) -> Path:
    """(``rec``: a :class:`labconsole.trial_report.TrialRecord`.) pH, EC and balance over lab time, one panel each: the readings (at the instruments' rate
    where the recording has them), settled measurements as dots, the goal as a band."""
    plt = _pyplot()
    goal = rec.goal
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7.5))
    panels = ((axes[0], 3, "ph", "pH", goal.get("target_ph"), goal.get("ph_tolerance")),
              (axes[1], 4, "ec", "EC (uS/cm)", goal.get("target_ec_us_cm") if goal.get("task") == "phec" else None, goal.get("ec_tolerance_us_cm")),
              (axes[2], 1, "balance", "balance (g)", None, None))
    for ax, index, key, label, target, tol in panels:
        xs, ys = _series(rec, index)
        has_data = any(y == y for y in ys)
        ax.plot(xs, ys, color=COLOURS[key], linewidth=1.2, label=f"{label.split(' ')[0]} reading")
        column = {"ph": 1, "ec": 2}.get(key)  # of (t, pH, EC) in rec.measures
        settled = [(m[0], float(m[column])) for m in rec.measures if column and isinstance(m[column], (int, float))]
        if settled:
            ax.plot([t for t, _ in settled], [v for _, v in settled], "o", color=COLOURS["settled"], markersize=4, label="settled measurement")
        if target is not None:
            band = float(tol or 0.0)
            ax.axhspan(float(target) - band, float(target) + band, color=COLOURS["goal"], alpha=0.15, label=f"goal {target:g} +- {band:g}")
        if key == "balance" and goal.get("task") == "pour" and goal.get("target_mass_g"):
            ax.axhline(float(goal["target_mass_g"]), color=COLOURS["goal"], linestyle="--", linewidth=1, label=f"goal {goal['target_mass_g']:g} g")
        ax.set_ylabel(label)
        if not has_data and not settled:
            ax.text(0.5, 0.5, "no reading", transform=ax.transAxes, ha="center", va="center", color="grey")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    axes[2].set_xlabel("lab time (s)")
    fig.suptitle(f"{rec.start.get('trial_id', rec.path.stem)}: {rec.start.get('goal_text', '')}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_pours(rec: Any, pours: list[Any], path: Path) -> Path:
    """The balance during each pour, from the pour's start (net of what was on the pan then),
    against the mass it was asked for."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    cmap = plt.get_cmap("tab10")
    for i, p in enumerate(pours):
        window = [(t, g) for t, g, *_ in rec.sensors if p.t_start - 1e-6 <= t <= p.t_end + 1e-6 and isinstance(g, (int, float))]
        colour = cmap(i % 10)
        if window:
            t0, g0 = window[0]
            ax.plot([t - t0 for t, _ in window], [g - g0 for _, g in window], color=colour, linewidth=1.4,
                    label=f"step {p.step}: {p.target_g:g} g asked" + ("" if p.ok else f" ({p.feedback.get('fault', 'fault')})"))
        ax.axhline(p.target_g, color=colour, linestyle="--", linewidth=0.8, alpha=0.7)
    ax.set_xlabel("time since the pour started (s, lab time)")
    ax.set_ylabel("balance, net of the start (g)")
    ax.set_title(f"{rec.start.get('trial_id', rec.path.stem)}: the balance during each pour (dashed: asked)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
