"""Figures of the robustness study (uncertainty sweep, Monte Carlo, disturbances).

Drawn from the section's data by :func:`study.robustness.robustness_section`;
written atomically with :func:`study.atomic.save_figure`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from study.atomic import save_figure
from study.robustness_names import CONTROLLERS, METRIC_TEXT, MISSIONS, REPORTED_METRICS

def _styles():
    try:
        from study.figures import CONTROLLER_STYLES
        return CONTROLLER_STYLES
    except ImportError:  # pragma: no cover - the report's figures module is optional here
        return {}


def _style(controller: str) -> dict:
    style = _styles().get(controller, {})
    return {"label": style.get("label", controller), "color": style.get("color"),
            "linestyle": style.get("linestyle", "-")}


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def sweep_figure(sweep: Mapping, path: Path) -> Path:
    """Cost bound, worst-vertex max real part and vertex IAE against p, both planes (PNG)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(12.0, 6.4), dpi=110)
    for row, plane in enumerate(("vertical", "horizontal")):
        data = sweep[plane]
        p = np.array(data["percent"], dtype=float)

        def series(key):
            return np.array([np.nan if v is None else v for v in data[key]], dtype=float)

        ax = axes[row, 0]
        ax.semilogy(p, series("cost_bound"), "o-", color="#1f5fa8")
        infeasible = ~np.array(data["feasible"], dtype=bool)
        if infeasible.any():
            ax.plot(p[infeasible], np.ones(infeasible.sum()), "rx", label="LMI infeasible")
            ax.legend(fontsize=7)
        ax.set_ylabel("guaranteed-cost bound tr Z")
        ax.set_title(f"{plane}: optimal robust LMI (feasible up to {data['margin_percent']:.2f} %"
                     + (", the model's limit)" if data["margin_capped_by_model"] else ")")
                     if data["margin_percent"] is not None else f"{plane}: LMI infeasible at 0 %", fontsize=9)
        ax = axes[row, 1]
        ax.plot(p, series("worst_vertex_max_real"), "o-", color="#1f5fa8", label="gain designed at p")
        ax.plot(p, series("gain_10_worst_vertex_max_real"), "s--", color="#ff7f0e", label="gain designed at 10 %")
        ax.plot(p, series("paper_gain_worst_vertex_max_real"), "^:", color="#2ca02c", label="paper's printed gain")
        ax.axhline(0.0, color="black", linewidth=0.8)
        ax.set_ylabel("worst-vertex max Re λ [1/s]")
        ax.set_title(f"{plane}: linear closed loop at the vertices", fontsize=9)
        ax.legend(fontsize=7)
        ax = axes[row, 2]
        ax.plot(p, series("worst_vertex_iae"), "o-", color="#1f5fa8", label="gain designed at p")
        ax.plot(p, series("gain_10_worst_vertex_iae"), "s--", color="#ff7f0e", label="gain designed at 10 %")
        ax.set_ylabel("worst-vertex " + data["metric"].split("∫")[0].strip())
        ax.set_title(f"{plane}: nonlinear {data['mission']} at the 4 vertices", fontsize=9)
        ax.legend(fontsize=7)
        for ax in axes[row]:
            ax.set_xlabel("p [%] on the plane's two added masses")
            ax.grid(True, linewidth=0.4, alpha=0.6)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def _mc_metrics(mission: str) -> list[str]:
    return [k for k in REPORTED_METRICS if not (mission == "fig5_depth_steps" and k == "cross_track_rms_after_transient_m")]


def monte_carlo_figures(draws: Mapping, percents: Sequence[float], out_dir: Path) -> dict[str, str]:
    """Violin/box plots and empirical CDFs per mission (PNG); ``{name: file name}``."""
    plt = _pyplot()
    files = {}
    results = draws["results"]
    for mission in MISSIONS:
        metrics = _mc_metrics(mission)
        controllers = [c for c in CONTROLLERS if (mission, float(percents[0]), c) in results]
        if not controllers:
            continue
        for kind in ("box", "ecdf"):
            fig, axes = plt.subplots(len(percents), len(metrics), figsize=(4.2 * len(metrics), 3.2 * len(percents)),
                                     dpi=110, squeeze=False)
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
                            ax.set_xticklabels([f"{c}\n({v.size})" for c, v in present], fontsize=7)
                            ax.set_ylabel(("log10 " if positive else "") + METRIC_TEXT[metric], fontsize=7)
                    else:
                        for c, v in groups:
                            if v.size:
                                x = np.sort(v)
                                ax.step(x, np.arange(1, x.size + 1) / d["failed"].size, where="post", **_style(c))
                        ax.set_xscale("log")
                        ax.set_ylim(0, 1.02)
                        ax.set_xlabel(METRIC_TEXT[metric], fontsize=7)
                        ax.set_ylabel("fraction of all draws ≤ x", fontsize=7)
                        if row == 0 and col == 0:
                            ax.legend(fontsize=6, loc="lower right")
                    none = [c for c, v in groups if not v.size]
                    ax.set_title(f"{mission}, ±{p:g} %" + (f"; no completed draw: {', '.join(none)}" if none else ""),
                                 fontsize=8)
                    ax.grid(True, linewidth=0.4, alpha=0.6)
            fig.suptitle("Monte Carlo: " + ("distributions (violin + 5-95 % box; draws that completed)" if kind == "box"
                                            else "empirical CDFs over all draws (aborted draws never reach 1)"),
                         fontsize=9)
            fig.tight_layout()
            name = f"monte_carlo_{kind}_{mission}"
            save_figure(fig, out_dir / f"{name}.png")
            plt.close(fig)
            files[name] = f"{name}.png"
    return files


def disturbance_figure(section: Mapping, runs: Mapping, path: Path) -> Path:
    """Metrics per disturbance case and controller (bars) and cross-track error of the combined case."""
    plt = _pyplot()
    cases = list(section["cases"])
    controllers = [c for c in CONTROLLERS if c in next(iter(section["cases"].values()))["controllers"]]
    fig, axes = plt.subplots(2, 2, figsize=(12.0, 6.8), dpi=110)
    width = 0.8 / max(1, len(controllers))
    for ax, metric in zip(axes.flat[:3], ("cross_track_rms_after_transient_m", "depth_iae", "control_energy")):
        for j, c in enumerate(controllers):
            values = [section["cases"][case]["controllers"][c][metric] for case in cases]
            heights = [np.nan if v is None else v for v in values]
            x = np.arange(len(cases)) + (j - (len(controllers) - 1) / 2) * width
            ax.bar(x, heights, width, color=_style(c)["color"], label=_style(c)["label"])
            for xi, v in zip(x, values):
                if v is None:  # aborted: mark at the bottom of the axes
                    ax.text(xi, 0.02, "×", ha="center", va="bottom", color=_style(c)["color"] or "red",
                            fontsize=10, fontweight="bold", transform=ax.get_xaxis_transform())
        ax.set_yscale("log")
        ax.set_xticks(range(len(cases)))
        ax.set_xticklabels(cases, fontsize=7, rotation=15)
        ax.set_ylabel(METRIC_TEXT[metric], fontsize=8)
        ax.grid(True, axis="y", linewidth=0.4, alpha=0.6)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(controllers), fontsize=8)
    axes[0, 0].set_title("× (in the controller's colour) = run aborted: left the safety bounds", fontsize=8)
    ax = axes[1, 1]
    for c in controllers:
        run = runs.get("combined", {}).get(c)
        if run is not None:
            ax.plot(run["time"], run["series"]["cross_track_error"], **_style(c))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("cross-track error y_e [m]")
    ax.set_title("combined disturbances: cross-track error", fontsize=8)
    ax.set_ylim(-10, 10)
    ax.grid(True, linewidth=0.4, alpha=0.6)
    fig.suptitle("3D circle mission under disturbances (nominal vehicle)", fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    save_figure(fig, path)
    plt.close(fig)
    return path


