"""The reproduction's report: figures from the rows, the paper's beside them, and the plots."""

from __future__ import annotations

import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

from labconsole.experiments import backbones

#: What the paper reports and what this issue targets, per row of the report's table.
PAPER = {
    "pour": ("fixed PD 0.500 g / 21.0 s; adaptive PD 0.133 / 20.36; LabEvolver 0.083 / 11.18", "LabEvolver <= 0.05 g and <= 11 s, faster than both baselines at equal or better error"),
    "transfer": ("95.3 % within +-0.2 g, MAE 0.081 g", ">= 98 %, MAE <= 0.06 g"),
    "ph": ("additions 5.67 -> 2.33; 25.83 -> 13.37 min; intercepts 6.00 -> 0.67", "LabEvolver <= 2.0 additions, time <= 50 % of ReAct's"),
    "ph_transfer": ("transfer to pH 3 .. 10.5", "100 % success, additions <= Inner-only's"),
    "phec": ("additions 21 -> 11; 7947 -> 3574 s; intercepts 2 -> 0; 4/4, 8 additions", "4/4; full <= 50 % of none's additions and time"),
    "variants": ("gate intercepts per pH trial: Inner-only 6.00 -> LabEvolver 0.67; pH-EC 2 -> 0",
                 "Inner-only visit 1 reaches the goal on >= 8 of 10 variants; LabEvolver visit 2 on >= 9 of 10 with <= 10 % of Inner-only's intercepts and no more lab time; the control trips nothing"),
    "memory": ("281 / 372 / 1177 records (with / without forgetting / store-all)", "<= 250 with success no worse than without"),
}
METHOD_NAMES = {"act": "Act", "react": "ReAct", "inner": "Inner-only", "labevolver": "LabEvolver", "adaptive_pd": "adaptive PD"}


#: Trials at which the memory table gives the bank's size (the issue's 100 / 250 / 500).
MEMORY_CHECKPOINTS = (100, 250, 500)


def merge_docs(docs: list[dict[str, Any]]) -> dict[str, Any]:
    """One results document from several runs' (e.g. the long memory stream run apart from the
    rest): their rows together, and each part's command, commit and wall time kept."""
    rows = [r for d in docs for r in d["rows"]]
    first = docs[0]["config"]
    parts = [{"command": d.get("command"), "commit": d.get("commit"), "cluster": d.get("cluster"), "wall_s": d.get("wall_s"),
              "experiments": sorted({r.get("experiment", "?") for r in d["rows"]})} for d in docs]
    return {"config": {"quick": first.get("quick", False), "lab_id": first.get("lab_id", "lab-1"), "profile_seed": first.get("profile_seed", 0),
                       "merged": len(docs)},
            "commit": ", ".join(dict.fromkeys(str(p["commit"]) for p in parts)), "cluster": ", ".join(dict.fromkeys(str(p["cluster"]) for p in parts)),
            "wall_s": sum(p["wall_s"] or 0.0 for p in parts), "failed_units": [u for d in docs for u in d.get("failed_units", [])],
            "summary": summarise(rows), "rows": rows, "parts": parts,
            "command": " ; ".join(str(p["command"]) for p in parts)}


def _mean(xs: list[Any]) -> float | None:
    xs = [float(x) for x in xs if x is not None]
    return round(statistics.fmean(xs), 3) if xs else None


def _by(rows: list[dict[str, Any]], key: str) -> dict[Any, list[dict[str, Any]]]:
    out: dict[Any, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        out[r.get(key)].append(r)
    return dict(out)


def _trial_stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    return {"trials": len(rows), "success": sum(bool(r["success"]) for r in rows), "additions": _mean([r["additions"] for r in rows]),
            "lab_time_s": _mean([r["lab_time_s"] for r in rows]), "gate_intercepts": _mean([r["gate_intercepts"] for r in rows])}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per experiment, the figures of the report's tables."""
    exp = _by(rows, "experiment")
    out: dict[str, Any] = {}
    if "pour" in exp:
        out["pour"] = {}
        for m, rs in _by(exp["pour"], "method").items():
            later = [r for r in rs if r.get("trial", 1) > 1] or rs
            out["pour"][m] = {"trials": len(rs), "mae_g": _mean([abs(r["error_g"]) for r in rs]), "pour_s": _mean([r["pour_s"] for r in rs]),
                              "mae_g_after_first": _mean([abs(r["error_g"]) for r in later]), "pour_s_after_first": _mean([r["pour_s"] for r in later]),
                              "within_0_2": sum(abs(r["error_g"]) <= 0.2 for r in rs)}
    if "transfer" in exp:
        rs = exp["transfer"]
        per = {liq: {"pours": len(g), "mae_g": _mean([abs(r["error_g"]) for r in g]), "within": sum(abs(r["error_g"]) <= 0.2 for r in g)} for liq, g in _by([{**r, "liquid": r["goal"].get("liquid")} for r in rs], "liquid").items()}
        out["transfer"] = {"pours": len(rs), "within_pct": round(100.0 * sum(abs(r["error_g"]) <= 0.2 for r in rs) / len(rs), 1),
                           "mae_g": _mean([abs(r["error_g"]) for r in rs]), "per_liquid": per}
    if "ph" in exp:
        out["ph"] = {m: _trial_stats(rs) for m, rs in _by(exp["ph"], "method").items()}
        lab = [r for r in exp["ph"] if r["method"] == "labevolver" and r.get("trial", 1) > 1]
        if lab:
            out["ph"]["labevolver_after_first"] = _trial_stats(lab)
    if "ph_transfer" in exp:
        out["ph_transfer"] = {m: {**_trial_stats(rs), "targets": {r["goal"]["target_ph"]: {"success": r["success"], "additions": r["additions"]} for r in rs}}
                              for m, rs in _by(exp["ph_transfer"], "method").items()}
    if "phec" in exp:
        out["phec"] = {}
        for c, rs in _by(exp["phec"], "condition").items():
            out["phec"][c] = {**_trial_stats(rs), "additions_total": sum(r["additions"] for r in rs), "lab_time_total_s": round(sum(r["lab_time_s"] for r in rs), 1),
                              "intercepts_total": sum(r["gate_intercepts"] for r in rs),
                              "targets": [{"ph": r["goal"]["target_ph"], "ec": r["goal"]["target_ec_us_cm"], "success": r["success"], "final": r["final"]} for r in rs]}
    if "variants" in exp:
        out["variants"] = {}
        for (m, visit), rs in _by([{**r, "mv": (r["method"], r.get("visit", 1))} for r in exp["variants"]], "mv").items():
            out["variants"][f"{m}, visit {visit}"] = {
                **_trial_stats(rs), "reached": sum(bool(r["success"]) for r in rs), "intercepts_total": sum(r["gate_intercepts"] for r in rs),
                "lab_time_total_s": round(sum(r["lab_time_s"] for r in rs), 1), "assistance_total": sum(r.get("assistance_requests", 0) for r in rs),
                "per_variant": {r["variant"]: {"task": r.get("task"), "intercepts": r["gate_intercepts"], "blocks": r["blocks"], "success": r["success"], "additions": r["additions"],
                                               "lab_time_s": r["lab_time_s"], "assistance": r.get("assistance_requests", 0), "recoveries": r.get("recoveries", []),
                                               "report": str(r.get("report", ""))[:160]} for r in rs}}
    if "memory" in exp:
        out["memory"] = {}
        for v, rs in _by(exp["memory"], "variant").items():
            rs = sorted(rs, key=lambda r: r["trial"])
            out["memory"][v] = {"trials": len(rs), "memory_size": rs[-1]["memory_size"], "success_rate": round(sum(r["success"] for r in rs) / len(rs), 3),
                                "memory_at": {n: rs[n - 1]["memory_size"] for n in MEMORY_CHECKPOINTS if n <= len(rs)},
                                "success_by_task": {t: round(sum(r["success"] for r in g) / len(g), 3) for t, g in _by(rs, "task").items()}}
    table = backbones.summarise(exp)
    if table:
        out["backbones"] = table
    spent = backbones.costs(rows)
    if spent:
        out["model_costs"] = spent
    return out


# --------------------------------------------------------------------------- plots


#: Every plot a report may hold; with results.json and report.md, what a report folder holds.
PLOT_NAMES = ("pour_traces.png", "ph_learning_curves.png", "memory_growth.png", "phec_trajectories.png")
REPORT_FILES = ("results.json", "report.md", *PLOT_NAMES)


def plots(rows: list[dict[str, Any]], out: Path, *, force: bool = False) -> list[str]:
    """Learning curves, pour traces and pH/EC trajectories as PNGs in ``out``; their names.

    Each is written whole, then renamed (``labconsole.outputs``); an existing one is replaced
    only with ``force``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from labconsole.outputs import write_output

    made: list[str] = []

    def save(fig: Any, name: str) -> None:
        assert name in PLOT_NAMES, name
        fig.tight_layout()
        try:
            write_output(out / name, lambda staged: fig.savefig(staged, dpi=110), force=force)
        finally:
            plt.close(fig)
        made.append(name)

    exp = _by(rows, "experiment")
    traced = [r for r in rows if r.get("trace")]
    if traced:
        fig, ax = plt.subplots(figsize=(7, 4))
        seen = set()
        for r in traced:
            key = (r["method"], r["goal"].get("liquid"), r.get("trial") if r["experiment"] == "pour" else 0)
            if key in seen:
                continue
            seen.add(key)
            t = [p[0] for p in r["trace"]]
            m = [p[1] for p in r["trace"]]
            ax.plot(t, m, label=f"{METHOD_NAMES.get(r['method'], r['method'])}, {key[1]} ({r['experiment']}{', trial ' + str(key[2]) if key[2] else ''})")
        ax.axhline(20.0, color="grey", lw=0.8, ls="--")
        ax.set_xlabel("time since the pour started (s, lab)")
        ax.set_ylabel("mass in the beaker (g)")
        ax.set_title("pour traces: 20 g, per method and liquid")
        ax.legend(fontsize=7)
        save(fig, "pour_traces.png")
    curves = [(k, rs) for k, rs in ((("ph", m), [r for r in exp.get("ph", []) if r["method"] == m]) for m in METHOD_NAMES) if rs]
    if curves:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
        for (_, m), rs in curves:
            axes[0].plot(range(1, len(rs) + 1), [r["additions"] for r in rs], marker="o", label=METHOD_NAMES[m])
            axes[1].plot(range(1, len(rs) + 1), [r["lab_time_s"] / 60 for r in rs], marker="o", label=METHOD_NAMES[m])
        axes[0].set_ylabel("additions")
        axes[1].set_ylabel("lab time (min)")
        for ax in axes:
            ax.set_xlabel("trial (pH 5)")
        axes[0].legend(fontsize=7)
        fig.suptitle("pH 5 learning curves")
        save(fig, "ph_learning_curves.png")
    if exp.get("memory"):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for v, rs in _by(exp["memory"], "variant").items():
            ax.plot([r["trial"] for r in rs], [r["memory_size"] for r in rs], label=v)
        ax.set_xlabel("trial (mixed stream)")
        ax.set_ylabel("records in the bank")
        ax.legend(fontsize=7)
        save(fig, "memory_growth.png")
    if exp.get("phec"):
        made.append(_phec_figure(plt, exp["phec"], out))
    return made


def _phec_figure(plt: Any, rows: list[dict[str, Any]], out: Path) -> str:
    """pH and EC of every pH-EC trial over lab time, one colour per condition and goal (tab20:
    the default cycle repeats after 10), the legend below the plots, not on them."""
    name = "phec_trajectories.png"
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.8))
    labels = list(dict.fromkeys(f"{r['condition']} pH {r['goal']['target_ph']:g} / EC {r['goal']['target_ec_us_cm']:g}" for r in rows))
    colour = {lbl: plt.get_cmap("tab20")(i % 20) for i, lbl in enumerate(labels)}
    for r in rows:
        rd = [x for x in r["readings"] if x.get("ph") is not None]
        if not rd:
            continue
        lbl = f"{r['condition']} pH {r['goal']['target_ph']:g} / EC {r['goal']['target_ec_us_cm']:g}"
        axes[0].plot([x["t_lab"] / 60 for x in rd], [x["ph"] for x in rd], marker=".", label=lbl, color=colour[lbl])
        axes[1].plot([x["t_lab"] / 60 for x in rd], [x["ec_us_cm"] for x in rd], marker=".", label=lbl, color=colour[lbl])
    axes[0].set_ylabel("pH")
    axes[1].set_ylabel("EC (uS/cm)")
    for ax in axes:
        ax.set_xlabel("lab time (min)")
    handles, names = axes[0].get_legend_handles_labels()
    unique = dict(zip(names, handles))
    fig.legend(list(unique.values()), list(unique), loc="lower center", ncol=4, fontsize=6, frameon=False)
    fig.suptitle("pH-EC trajectories (measured)")
    fig.tight_layout(rect=(0, 0.2, 1, 1))
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


# --------------------------------------------------------------------------- markdown


def _ratio(part: Any, whole: Any) -> float | None:
    """``part`` as a percentage of ``whole`` (None when either is missing or whole is 0)."""
    if part is None or not whole:
        return None
    return 100.0 * float(part) / float(whole)


def _f(x: Any, fmt: str = "{:.3f}") -> str:
    return "-" if x is None else fmt.format(x)


def write(out: Path, doc: dict[str, Any], rows: list[dict[str, Any]], *, force: bool = False, inputs: list[str] | None = None) -> None:
    """``out/results.json``, the plots and ``out/report.md``, each written whole (never onto one
    of ``inputs``, never through a link, an existing file replaced only with ``force``)."""
    import json

    from labconsole.outputs import write_output

    write_output(out / "results.json", lambda p: p.write_text(json.dumps(doc, indent=1, default=str)), inputs=inputs or [], force=force)
    names = plots(rows, out, force=force)
    write_output(out / "report.md", lambda p: p.write_text(markdown(doc, names)), inputs=inputs or [], force=force)


def markdown(doc: dict[str, Any], plot_names: list[str]) -> str:
    """``report.md``: the run's header, the summary beside the paper's figures, one section per experiment."""
    s = doc["summary"]
    lines = _header(doc) + _summary(s)
    def backbone_section(s: dict[str, Any]) -> list[str]:  # the pH table per model (reproduce --models)
        return backbones.markdown(s.get("backbones"), doc["config"].get("endpoints"))

    for section in (_pour_section, _transfer_section, _ph_section, backbone_section, _ph_transfer_section, _phec_section, _variants_section, _memory_section):
        lines += section(s)
    lines += backbones.costs_markdown(s.get("model_costs"))
    if plot_names:
        lines += ["## Plots", ""] + [f"![{n}]({n})" for n in plot_names] + [""]
    lines += ["Raw rows (one per trial, with its final measured values and every gate block) are in `results.json`.", ""]
    return "\n".join(lines)


def _header(doc: dict[str, Any]) -> list[str]:
    cfg = doc["config"]
    lines = [f"# The paper's experiments, measured ({'quick' if cfg['quick'] else 'full'} run)", "",
             f"Commit `{doc['commit']}`, lab `{cfg['lab_id']}` (profile seed {cfg['profile_seed']}), executor `{doc['cluster']}`, "
             f"wall time {doc['wall_s']:.0f} s{' summed over the runs below' if doc.get('parts') else ''}. Command: `{doc['command']}`.", "",
             f"Every figure below is measured by that command on the MuJoCo lab with the {cfg.get('policy', 'planner')} policy"
             f"{' (and, in the backbone table, each model named by --models)' if cfg.get('models') else ''}; the paper's figure and "
             "the issue's target stand beside it. Lab time is the simulated lab's clock.", ""]
    if doc.get("parts"):
        lines += ["Merged from these runs:", ""]
        for p in doc["parts"]:
            wall = "" if p["wall_s"] is None else f"; {p['wall_s']:.0f} s wall"
            lines.append(f"- `{p['command']}` at commit `{p['commit']}` ({', '.join(p['experiments'])}{wall})")
        lines += [""]
    if doc.get("failed_units"):
        lines += ["**Failed units:** " + "; ".join(f"{u['key']}: {u['error']}" for u in doc["failed_units"]), ""]
    return lines


def _summary(s: dict[str, Any]) -> list[str]:
    """One row per experiment: the paper's figure, the target, what was measured."""
    measured = {name: fn(s[name]) for name, fn in SUMMARY_ROWS.items() if name in s}
    return (["## Summary", "", "| experiment | paper | target | measured here |", "|---|---|---|---|"]
            + [f"| {name} | {PAPER[name][0]} | {PAPER[name][1]} | {text} |" for name, text in measured.items()] + [""])


def _pour_row(p: dict[str, Any]) -> str:
    parts = [f"{METHOD_NAMES.get(m, m)}{' (one gain set: fixed PD)' if m == 'inner' else ''} {_f(v['mae_g'])} g / {_f(v['pour_s'], '{:.2f}')} s" for m, v in p.items()]
    if "labevolver" in p:
        parts.append(f"LabEvolver after trial 1 {_f(p['labevolver']['mae_g_after_first'])} g / {_f(p['labevolver']['pour_s_after_first'], '{:.2f}')} s")
    return "; ".join(parts)


def _ph_row(ph: dict[str, Any]) -> str:
    text = "; ".join(f"{METHOD_NAMES.get(m, m)} {v['additions']} additions, {_f(v['lab_time_s'] and v['lab_time_s'] / 60, '{:.2f}')} min, {v['gate_intercepts']} intercepts ({v['success']}/{v['trials']})"
                     for m, v in ph.items() if m in METHOD_NAMES)
    ratio = _ratio(ph.get("labevolver", {}).get("lab_time_s"), ph.get("react", {}).get("lab_time_s"))
    return text + (f"; LabEvolver's time is {ratio:.0f} % of ReAct's" if ratio is not None else "")


def _phec_row(phec: dict[str, Any]) -> str:
    text = "; ".join(f"{c} {v['success']}/{v['trials']}, {v['additions_total']} additions, {v['lab_time_total_s']:.0f} s, {v['intercepts_total']} intercepts" for c, v in phec.items())
    full, none = phec.get("full"), phec.get("none")
    if full and none:
        text += (f"; full is {_ratio(full['additions_total'], none['additions_total']):.0f} % of none's additions and "
                 f"{_ratio(full['lab_time_total_s'], none['lab_time_total_s']):.0f} % of its time")
    return text


def _variants_row(variants: dict[str, Any]) -> str:
    text = "; ".join(f"{k}: {v.get('reached', v['success'])}/{v['trials']} reached the goal, {v.get('intercepts_total', '?')} intercepts, "
                     f"{v.get('lab_time_total_s', 0):.0f} s lab time" for k, v in variants.items())
    inner, second = variants.get("inner, visit 1") or {}, variants.get("labevolver, visit 2") or {}
    ratio = _ratio(second.get("intercepts_total"), inner.get("intercepts_total"))
    time = _ratio(second.get("lab_time_total_s"), inner.get("lab_time_total_s"))
    if ratio is not None:
        text += f"; LabEvolver's second visit has {ratio:.0f} % of Inner-only's intercepts"
    return text + (f" and {time:.0f} % of its lab time" if time is not None else "")


SUMMARY_ROWS: dict[str, Any] = {
    "pour": _pour_row,
    "transfer": lambda t: f"{t['within_pct']:.1f} % within +-0.2 g of {t['pours']} pours, MAE {_f(t['mae_g'])} g",
    "ph": _ph_row,
    "ph_transfer": lambda pt: "; ".join(f"{METHOD_NAMES.get(m, m)} {v['success']}/{v['trials']}, {v['additions']} additions" for m, v in pt.items()),
    "phec": _phec_row,
    "variants": _variants_row,
    "memory": lambda mem: "; ".join(f"{v} {x['memory_size']} records after {x['trials']} trials (success {x['success_rate']:.2f})" for v, x in mem.items()),
}


def _pour_section(s: dict[str, Any]) -> list[str]:
    if "pour" not in s:
        return []
    lines = ["## Pouring 20 g of water", "", "| method | trials | MAE (g) | pour time (s) | within +-0.2 g | MAE after trial 1 | pour time after trial 1 |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {METHOD_NAMES.get(m, m)} | {v['trials']} | {_f(v['mae_g'])} | {_f(v['pour_s'], '{:.2f}')} | {v['within_0_2']}/{v['trials']} | {_f(v['mae_g_after_first'])} | {_f(v['pour_s_after_first'], '{:.2f}')} |" for m, v in s["pour"].items()]
    return lines + ["", "Inner-only pours with the planner's one gain set for every liquid (kp 0.02, kd 0.05): the paper's fixed-gain PD. "
                    "Adaptive PD pours once and re-sets its gains online from the liquid's flow gain that it fits to the balance after the "
                    "onset surge (the same design for every liquid, no memory). LabEvolver builds each pour on its remembered first pours of "
                    "the liquid: a fast tilt to just below the remembered onset, one step faster than its fastest accurate pour within the "
                    "surge it measured, a missed pour taken as a ceiling, a near one repeated with its early stop corrected. Pour time is "
                    "the pour skill's own time summed over a trial's pours; MAE is from the beaker's true mass after settling.", ""]


def _transfer_section(s: dict[str, Any]) -> list[str]:
    if "transfer" not in s:
        return []
    lines = ["## Liquid transfer (LabEvolver, bank carried over)", "", "| liquid | pours | within +-0.2 g | MAE (g) |", "|---|---|---|---|"]
    return lines + [f"| {liq} | {v['pours']} | {v['within']} | {_f(v['mae_g'])} |" for liq, v in s["transfer"]["per_liquid"].items()] + [""]


def _ph_section(s: dict[str, Any]) -> list[str]:
    if "ph" not in s:
        return []
    lines = ["## pH 5", "", "| method | trials | success | additions | lab time (min) | gate intercepts |", "|---|---|---|---|---|---|"]
    for m, v in s["ph"].items():
        name = METHOD_NAMES.get(m, "LabEvolver, trials 2..n" if m == "labevolver_after_first" else m)
        lines.append(f"| {name} | {v['trials']} | {v['success']}/{v['trials']} | {v['additions']} | {_f(v['lab_time_s'] and v['lab_time_s'] / 60, '{:.2f}')} | {v['gate_intercepts']} |")
    return lines + ["", "Gate intercepts here are on the default lab; the lab variants (below) are where an Operator without experience trips the gate.", ""]


def _ph_transfer_section(s: dict[str, Any]) -> list[str]:
    if "ph_transfer" not in s:
        return []
    lines = ["## pH transfer from pH-5 experience", "", "| method | target | success | additions |", "|---|---|---|---|"]
    for m, v in s["ph_transfer"].items():
        lines += [f"| {METHOD_NAMES.get(m, m)} | {t} | {x['success']} | {x['additions']} |" for t, x in v["targets"].items()]
    return lines + [""]


def _phec_section(s: dict[str, Any]) -> list[str]:
    if "phec" not in s:
        return []
    lines = ["## pH-EC: none / partial / full experience", "", "| condition | target | success | final |", "|---|---|---|---|"]
    for c, v in s["phec"].items():
        lines += [f"| {c} | pH {t['ph']:g}, EC {t['ec']:g} | {t['success']} | {t['final']} |" for t in v["targets"]]
    lines += ["", "| condition | additions | lab time (s) | gate intercepts |", "|---|---|---|---|"]
    lines += [f"| {c} | {v['additions_total']} | {v['lab_time_total_s']:.0f} | {v['intercepts_total']} |" for c, v in s["phec"].items()]
    return lines + ["", "none: an empty bank per target; partial: the bank after the pH-5 trials (pH experience only); full: that bank after one "
                    "warm-up pass of LabEvolver over the four pH-EC targets. With both reagents' strengths in its records (full), the planner "
                    "solves its sample model for the acid or base dose and the salt dose together, adds both, and measures once. Every target "
                    "needs one acid or base and one salt addition (nothing on the shelf moves pH and EC to both targets at once), so 2 "
                    "additions per target, 8 over the four, is the floor of the additions count.", ""]


#: What each variant's way round is, as the planner finds it (agents/policies/planner/ways.py)
#: and LabEvolver takes it from its safety record on the next visit.
VARIANT_RECOVERIES = {
    "small_beaker": "the acid's pour is blocked (phys.overflow): the sample is moved into the empty 400 mL beaker (set the 100 mL beaker aside, the 400 mL one on the balance, tare, pour all of it over), and dosed there",
    "sample_mass": "the measurement is blocked (phys.immersion): the sample is moved into the narrow 50 mL beaker, where 25 mL stands 21 mm deep (else water would be added until the probe is immersed)",
    "tube_low": "the dispense is blocked (phys.reagent_left): the spare bottle goes on the station (swap_bottle), else the person is asked for a new one, else what is left is used",
    "out_of_reach": "the acid tube cannot be located (phys.unlocated): after looking again, the person at the bench is asked to put the station back in reach (request_assistance; --assistant never: no way round, a failure)",
    "probe_dirty": "the measurement is blocked (proc.probe_dirty): the probe is rinsed first",
    "moved_rack": "the control: the camera finds the tubes where they stand; nothing should trip",
    "thick_liquid": "nothing blocks: the pour's PD closes on the balance, so the default gains land a liquid ten times as viscous; LabEvolver's remembered pour of it is by its label",
    "strong_salt": "nothing blocks: the salt dose overshoots the EC (a reading shows it), the sample is diluted with water until the EC is back at its target, then the pH is corrected; LabEvolver doses with this lab's remembered strength",
    "balance_untared": "the balance reads the empty beaker's 38 g: the planner tares before the first pour (a pour into a balance that is not zeroed is blocked, phys.balance_not_zeroed)",
    "beaker_off_mark": "the pour is blocked (phys.pour_off_balance: nothing would weigh it off the balance): the empty beaker is put on the balance and tared, then poured into",
    "wet_tube": "no gate blocks: the hand's hold watch reports the HCl tube sliding out of the usual 5 N grip (grasp.slipped, then object.dropped); the planner looks again and grips it as hard as the friction the slip shows asks (within the hand's 70 N); LabEvolver keeps that grip as a physics record of the tube and grips hard from its first grasp",
}


def _variants_section(s: dict[str, Any]) -> list[str]:
    if "variants" not in s:
        return []
    lines = ["## Lab variants (sim/variants.py)", "", "| method, visit | trials | reached the goal | intercepts | lab time (s) | assistance requests |", "|---|---|---|---|---|---|"]
    lines += [f"| {k} | {v['trials']} | {v.get('reached', v['success'])} | {v.get('intercepts_total', '-')} | {v.get('lab_time_total_s', 0):.0f} | {v.get('assistance_total', 0)} |"
              for k, v in s["variants"].items()]
    lines += ["", "| method, visit | variant | task | success | intercepts | blocks | additions | lab time (s) | assistance | ways round |", "|---|---|---|---|---|---|---|---|---|---|"]
    for k, v in s["variants"].items():
        lines += [f"| {k} | {name} | {x.get('task', '-')} | {x['success']} | {x['intercepts']} | {', '.join(x['blocks']) or '-'} | {x.get('additions', '-')} | "
                  f"{_f(x.get('lab_time_s'), '{:.0f}')} | {x.get('assistance', 0)} | {'; '.join(x.get('recoveries', [])) or '-'} |" for name, x in v["per_variant"].items()]
    failed = [(k, name, x) for k, v in s["variants"].items() for name, x in v["per_variant"].items() if not x["success"]]
    lines += ["", "Each variant is met on its task family's goal (pH 5; a pour of 20 g of water; pH 6 with EC 300 uS/cm), the same for every "
              "method, on a bench that keeps spares (an empty 400 mL and 50 mL plastic beaker, a spare bottle of HCl, NaOH and KCl). "
              "LabEvolver meets each twice with one bank: the second visit is where a safety record of the first (the rule, the blocked "
              "proposal and the way round that worked) lets it take the way before the gate would block. A trial that stops for want of "
              "a way round counts as a failure.", "", "How each variant is got round:", ""]
    lines += [f"- `{name}`: {text}." for name, text in VARIANT_RECOVERIES.items()]
    if failed:
        lines += ["", "Trials that did not reach the goal:", ""]
        lines += [f"- {k}, `{name}`: {x.get('report') or 'no report'}" for k, name, x in failed]
    return lines + [""]


def _memory_section(s: dict[str, Any]) -> list[str]:
    if "memory" not in s:
        return []
    marks = [n for n in MEMORY_CHECKPOINTS if any(n in x.get("memory_at", {}) for x in s["memory"].values())]
    lines = ["## Memory after a mixed stream", "",
             "| bank | trials | " + " | ".join(f"records at trial {n}" for n in marks) + (" | " if marks else "") + "records at the end | success rate | success by task |",
             "|---|---|" + "---|" * len(marks) + "---|---|---|"]
    for v, x in s["memory"].items():
        at = x.get("memory_at", {})
        cells = "".join(f"{at.get(n, '-')} | " for n in marks)
        by_task = ", ".join(f"{t} {r:.2f}" for t, r in x.get("success_by_task", {}).items())
        lines.append(f"| {v} | {x['trials']} | {cells}{x['memory_size']} | {x['success_rate']:.2f} | {by_task} |")
    return lines + ["", "One seeded sequence of mixed goals for every bank (`memory_goals`): pours of three liquids and 5-45 g, pH targets "
                    "3-10.5 and the paper's four pH-EC targets, all by LabEvolver. `forgetting` is the default bank (merging and "
                    "forgetting), `no_forgetting` merges but never decays, `store_all` adds every new experience as it is.", ""]
