"""Figures of the robustness study (uncertainty sweep, Monte Carlo, disturbances).

Drawn from the section's data by :func:`study.montecarlo.robustness.robustness_section`;
written atomically with :func:`study.atomic.save_figure`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from study.atomic import save_figure
from study.report.figures import CONTROLLER_STYLES, log_axis
from study.montecarlo.names import CONTROLLERS, METRIC_AXIS_LABELS, MISSIONS, REPORTED_METRICS


def _style(controller: str) -> dict:
    style = CONTROLLER_STYLES.get(controller, {})
    return {"label": style.get("label", controller), "color": style.get("color"),
            "linestyle": style.get("linestyle", "-")}


#: Font sizes [pt] of the robustness figures (and of Fig. 8's divergence figure).
FONT_SIZES = {"font.size": 8.5, "axes.titlesize": 8.5, "axes.labelsize": 8.5, "xtick.labelsize": 8.0,
              "ytick.labelsize": 8.0, "legend.fontsize": 7.5}


def style():
    """The complete matplotlib settings of the robustness figures, as a context: matplotlib's defaults
    (whatever the process set before) with :data:`FONT_SIZES`.  Each figure here is drawn and saved
    inside it (matplotlib reads some settings only when saving, e.g. the tick spacing), so it depends on
    its data alone, and nothing set inside leaks into the figures drawn after it in the same process
    (or in a process forked from it, :func:`study.background.map_forked`)."""
    import matplotlib.style

    return matplotlib.style.context(FONT_SIZES, after_reset=True)


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


#: Resolution of the robustness PNGs: a 12 in figure is 2,880 px, over twice its ~1,180 px on the page.
DPI = 240
#: Colour of "the gain re-designed at each p" (not a controller of the study; the 10 % gain is the
#: proposed controller and has its colour).
REDESIGNED_COLOUR = "#444444"


def sweep_figure(sweep: Mapping, path: Path) -> Path:
    """Cost bound, worst-vertex max real part and vertex IAE against p, both planes (PNG), in :func:`style`."""
    with style():
        return _sweep_figure(sweep, path)


def _sweep_figure(sweep: Mapping, path: Path) -> Path:
    plt = _pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(12.0, 6.4), dpi=DPI)
    proposed = _style("proposed")["color"]
    printed = _style("paper_gain")["color"]
    for row, plane in enumerate(("vertical", "horizontal")):
        data = sweep[plane]
        p = np.array(data["percent"], dtype=float)

        def series(key):
            return np.array([np.nan if v is None else v for v in data[key]], dtype=float)

        ax = axes[row, 0]
        ax.semilogy(p, series("cost_bound"), "o-", color=REDESIGNED_COLOUR)
        log_axis(ax.yaxis)
        infeasible = ~np.array(data["feasible"], dtype=bool)
        if infeasible.any():
            ax.plot(p[infeasible], np.ones(infeasible.sum()), "rx", label="LMI infeasible")
            ax.legend()
        ax.set_ylabel("guaranteed-cost bound tr Z")
        ax.set_title(f"{plane}: optimal robust LMI (feasible up to {data['margin_percent']:.2f} %"
                     + (", the model's limit)" if data["margin_capped_by_model"] else ")")
                     if data["margin_percent"] is not None else f"{plane}: LMI infeasible at 0 %")
        ax = axes[row, 1]
        ax.plot(p, series("worst_vertex_max_real"), "o-", color=REDESIGNED_COLOUR, label="gain re-designed at p")
        ax.plot(p, series("gain_10_worst_vertex_max_real"), "s--", color=proposed,
                label="gain designed at 10 % (proposed)")
        ax.plot(p, series("paper_gain_worst_vertex_max_real"), "^:", color=printed, label="paper's printed gain")
        ax.axhline(0.0, color="black", linewidth=0.8)
        ax.set_ylabel("worst-vertex max Re λ [1/s]")
        ax.set_title(f"{plane}: linear closed loop at the vertices")
        ax.legend()
        ax = axes[row, 2]
        ax.plot(p, series("worst_vertex_iae"), "o-", color=REDESIGNED_COLOUR, label="gain re-designed at p")
        ax.plot(p, series("gain_10_worst_vertex_iae"), "s--", color=proposed, label="gain designed at 10 % (proposed)")
        ax.set_ylabel("worst-vertex " + data["metric"].split("∫")[0].strip())
        ax.set_title(f"{plane}: nonlinear {_MISSION_TEXT.get(data['mission'], data['mission'])} at the 4 vertices")
        ax.legend()
        for ax in axes[row]:
            ax.set_xlabel("p [%] on the plane's two added masses")
            ax.grid(True, linewidth=0.4, alpha=0.6)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


#: Short controller names for crowded axes.
_SHORT = {"proposed": "proposed", "proposed_corrected": "corrected", "paper_gain": "printed K", "lqr": "LQR",
          "anfsmc": "ANFSMC"}
_MISSION_TEXT = {"fig5_depth_steps": "depth steps (Fig. 5)", "fig7_yaw_steps": "yaw steps (Fig. 7)",
                 "fig9_circle_3d": "3D circle (Fig. 9)"}


def _mc_metrics(mission: str) -> list[str]:
    return [k for k in REPORTED_METRICS if not (mission == "fig5_depth_steps" and k == "cross_track_rms_after_transient_m")]


def monte_carlo_figures(draws: Mapping, percents: Sequence[float], out_dir: Path, processes: int = 2) -> dict[str, str]:
    """Violin/box plots and empirical CDFs per mission (PNG), drawn on ``processes`` forked processes;
    ``{name: file name}``."""
    from study.background import map_forked

    results = draws["results"]
    figures = [(mission, kind) for mission in MISSIONS
               if any((mission, float(percents[0]), c) in results for c in CONTROLLERS) for kind in ("box", "ecdf")]
    names = map_forked(lambda figure: _monte_carlo_figure(results, percents, *figure, out_dir), figures, processes)
    return {name: f"{name}.png" for name in names}


def _monte_carlo_figure(results: Mapping, percents: Sequence[float], mission: str, kind: str, out_dir: Path) -> str:
    """One of :func:`monte_carlo_figures` (``kind`` ``"box"`` or ``"ecdf"``), in :func:`style`; its name."""
    with style():
        return _draw_monte_carlo_figure(results, percents, mission, kind, out_dir)


def _draw_monte_carlo_figure(results: Mapping, percents: Sequence[float], mission: str, kind: str,
                             out_dir: Path) -> str:
    plt = _pyplot()
    metrics = _mc_metrics(mission)
    controllers = [c for c in CONTROLLERS if (mission, float(percents[0]), c) in results]
    fig, axes = plt.subplots(len(percents), len(metrics), figsize=(4.2 * len(metrics), 3.2 * len(percents)),
                             dpi=DPI, squeeze=False)
    for row, p in enumerate(percents):
        for col, metric in enumerate(metrics):
            ax = axes[row, col]
            groups = []
            for c in controllers:
                d = results[(mission, float(p), c)]
                values = np.asarray(d[REPORTED_METRICS[metric]])[~np.asarray(d["failed"], dtype=bool)]
                values = values[np.isfinite(values)]
                groups.append((c, values))
            if kind == "box":
                present = [(c, v) for c, v in groups if v.size]
                if present:
                    positive = all(np.all(v > 0) for _, v in present)
                    data = [np.log10(v) if positive else v for _, v in present]
                    parts = ax.violinplot(data, showmedians=False, showextrema=False)
                    for body, (c, _) in zip(parts["bodies"], present):
                        body.set_facecolor(_style(c)["color"] or "#cccccc")
                        body.set_alpha(0.35)
                    ax.boxplot(data, whis=(5, 95), showfliers=False, widths=0.25)
                    ax.set_xticks(range(1, len(present) + 1))
                    ax.set_xticklabels([f"{_SHORT.get(c, c)}\n({v.size})" for c, v in present])
                    ax.set_ylabel(("log10 " if positive else "") + METRIC_AXIS_LABELS[metric])
            else:
                for c, v in groups:
                    if v.size:
                        x = np.sort(v)
                        ax.step(x, np.arange(1, x.size + 1) / d["failed"].size, where="post", **_style(c))
                ax.set_xscale("log")
                log_axis(ax.xaxis)
                ax.set_ylim(0, 1.02)
                ax.set_xlabel(METRIC_AXIS_LABELS[metric])
                ax.set_ylabel("fraction of all draws ≤ x")
                if row == 0 and col == 0:
                    ax.legend(loc="lower right")
            none = [c for c, v in groups if not v.size]
            ax.set_title(f"{_MISSION_TEXT.get(mission, mission)}, ±{p:g} %"
                         + (f"; no completed draw: {', '.join(_SHORT.get(c, c) for c in none)}" if none else ""))
            ax.grid(True, linewidth=0.4, alpha=0.6)
    fig.suptitle("Monte Carlo: " + ("distributions (violin + 5-95 % box; draws that completed)" if kind == "box"
                                    else "empirical CDFs over all draws (aborted draws never reach 1)"))
    fig.tight_layout()
    name = f"monte_carlo_{kind}_{mission}"
    save_figure(fig, out_dir / f"{name}.png")
    plt.close(fig)
    return name


#: Markers of a disturbance run's outcome (Fig. R6): filled dot = success, open dot = completed outside
#: the success bounds (a failure), × at the top of the axes = aborted (a failure).
OUTCOME_MARKERS = {"success": "●", "outside": "○", "aborted": "×"}


def outcome_counts(outcomes: Mapping) -> dict:
    """``{case: {"success": k, "failure": m}}`` of :func:`study.report.labels.disturbance_outcomes`."""
    return {case: {"success": sum(o == "success" for o in runs.values()),
                   "failure": sum(o != "success" for o in runs.values())} for case, runs in outcomes.items()}


def disturbance_figure(section: Mapping, runs: Mapping, path: Path) -> Path:
    """:func:`disturbance_plot` written to ``path`` (PNG); the per-case success/failure counts it shows
    go into the PNG's text chunk ``outcomes`` (JSON of :func:`outcome_counts`)."""
    import json

    from study.report.labels import disturbance_outcomes

    with style():
        fig = disturbance_plot(section, runs)
        metadata = {"outcomes": json.dumps(outcome_counts(disturbance_outcomes(section)), sort_keys=True)}
        save_figure(fig, path, metadata=metadata)
    _pyplot().close(fig)
    return path


def disturbance_plot(section: Mapping, runs: Mapping):
    """Metrics per disturbance case and controller and the cross-track error of the combined case (a
    matplotlib Figure).  Each run's outcome (:func:`study.report.labels.run_outcome`) is its marker
    (:data:`OUTCOME_MARKERS`: ● success, ○ completed outside the section's ``success_bounds``, × aborted),
    and each case's tick label counts its successes; every marker and × carries the gid
    ``outcome:<case>:<controller>:<outcome>`` (on the first axes only, once per run).

    Dots, not bars: the metrics span decades (log axes), and a bar's height on a log axis depends on
    where the axis starts; a dot's position does not.  Drawn in :func:`style` (save it in :func:`style`
    too, as :func:`disturbance_figure` does).
    """
    with style():
        return _disturbance_plot(section, runs)


def _disturbance_plot(section: Mapping, runs: Mapping):
    from study.report.labels import case_text, disturbance_outcomes

    plt = _pyplot()
    cases = list(section["cases"])
    controllers = [c for c in CONTROLLERS if c in next(iter(section["cases"].values()))["controllers"]]
    outcomes = disturbance_outcomes(section)
    counts = outcome_counts(outcomes)
    fig, axes = plt.subplots(2, 2, figsize=(12.0, 6.8), dpi=DPI)
    width = 0.8 / max(1, len(controllers))
    for index, (ax, metric) in enumerate(zip(axes.flat[:3], ("cross_track_rms_after_transient_m", "depth_iae",
                                                             "control_energy"))):
        for j, c in enumerate(controllers):
            colour = _style(c)["color"]
            x = np.arange(len(cases)) + (j - (len(controllers) - 1) / 2) * width
            for xi, case in zip(x, cases):
                v = section["cases"][case]["controllers"][c][metric]
                outcome = outcomes[case][c]
                gid = f"outcome:{case}:{c}:{outcome}" if index == 0 else None
                if outcome == "aborted" or v is None:   # aborted: a cross at the top of the axes
                    text = ax.text(xi, 0.97, "×", ha="center", va="top", color=colour or "red",
                                   fontsize=11, fontweight="bold", transform=ax.get_xaxis_transform())
                    text.set_gid(gid)
                    continue
                (line,) = ax.plot([xi], [v], "o", color=colour, markersize=6,
                                  markerfacecolor=colour if outcome == "success" else "white", markeredgewidth=1.2)
                line.set_gid(gid)
        ax.margins(y=0.12)
        ax.set_yscale("log")
        log_axis(ax.yaxis)
        for k in range(1, len(cases)):
            ax.axvline(k - 0.5, color="0.85", linewidth=0.8)
        ax.set_xticks(range(len(cases)))
        ax.set_xticklabels([f"{case_text(c)}\n{counts[c]['success']} of {len(outcomes[c])} succeed" for c in cases],
                           rotation=0, fontsize=7.5)
        ax.set_xlim(-0.5, len(cases) - 0.5)
        ax.set_ylabel(METRIC_AXIS_LABELS[metric])
        ax.grid(True, axis="y", linewidth=0.4, alpha=0.6)
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], marker="o", linestyle="", color=_style(c)["color"], markersize=6) for c in controllers]
    fig.legend(handles, [_style(c)["label"] for c in controllers], loc="lower center", ncol=len(controllers),
               bbox_to_anchor=(0.5, 0.035), frameon=False)
    marks = [Line2D([], [], marker="o", linestyle="", color="0.3", markersize=6),
             Line2D([], [], marker="o", linestyle="", color="0.3", markerfacecolor="white", markersize=6),
             Line2D([], [], marker="x", linestyle="", color="0.3", markersize=6, markeredgewidth=2)]
    fig.legend(marks, ["success", "failure: completed outside the success bounds",
                       "failure: aborted (left the safety bounds)"], loc="lower center", ncol=3,
               bbox_to_anchor=(0.5, 0.0), frameon=False)
    bounds = str(section.get("success_bounds") or "").replace("<=", "≤")
    axes[0, 0].set_title("outcome per run: ● success, ○ completed outside the bounds, × aborted")
    ax = axes[1, 1]
    for c in controllers:
        run = runs.get("combined", {}).get(c)
        if run is not None:
            ax.plot(run["time"], run["series"]["cross_track_error"], **_style(c))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("cross-track error $y_e$ [m]")
    ax.set_title("combined disturbances: cross-track error")
    ax.set_ylim(-10, 10)
    ax.grid(True, linewidth=0.4, alpha=0.6)
    fig.suptitle("3D circle mission under disturbances (nominal vehicle)"
                 + (f"\nsuccess: the run completes with {bounds}" if bounds else ""))
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig
