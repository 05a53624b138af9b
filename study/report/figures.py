"""The report's figures (paper Figs. 5-9, robustness) from saved time series.

The time-series format, and saving and loading it, are in :mod:`study.report.timeseries`
(re-exported here).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["draw_panels", "load_panels", "SCHEMA_VERSION", "PATH_ENTRY", "CONTROLLER_STYLES", "TimeSeries", "Panel",
           "FigureSpec", "FIGURES", "save_timeseries", "load_timeseries", "validate_timeseries", "resample",
           "timeseries_from_runs", "panel_figure", "figure_panels", "missing_signals", "figure_to_png", "figure_to_svg",
           "ecdf_figure", "box_figure", "report_style", "FONT_SIZES", "log_axis", "metric_window", "window_text",
           "difference_iae"]


#: Label, colour and line style of each controller in every figure.
CONTROLLER_STYLES: dict[str, dict] = {
    "proposed": {"label": "proposed (our robust gain)", "color": "#1f5fa8", "linestyle": "-"},
    "proposed_corrected": {"label": "proposed, corrected laws", "color": "#e07b00", "linestyle": "-"},
    "paper_gain": {"label": "same loops, paper's printed K", "color": "#2ca02c", "linestyle": "--"},
    "anfsmc": {"label": "ANFSMC [40]", "color": "#d62728", "linestyle": "-."},
    "lqr": {"label": "nominal LQR", "color": "#9467bd", "linestyle": ":"},
}
#: Smallest depth range of the 3D panel, as a fraction of the horizontal extent.
MIN_DEPTH_SPAN = 0.05
_REFERENCE_STYLE = {"label": "desired", "color": "black", "linestyle": ":", "linewidth": 1.2}
_DEG = 180.0 / math.pi


from study.report.timeseries import (  # noqa: E402,F401 (re-exported)
    PATH_ENTRY, PRIMARY_CONDITION, SCHEMA_VERSION, TimeSeries, load_timeseries, resample, save_timeseries,
    timeseries_from_runs, validate_timeseries,
)


# ----------------------------------------------------------------------
@dataclass(frozen=True)
class Panel:
    """One panel of a paper figure.

    ``kind``: ``"time"`` (``signal`` against t, with ``reference`` drawn once
    if given), ``"xy"`` (plan view, y against x), ``"xyz"`` (3D) or ``"difference"``
    (|signal| of each of :data:`DIFFERENCE_CONTROLLERS` minus |signal| of :data:`DIFFERENCE_BASELINE`
    against t, the window of the scenario's after-transient metrics shaded, :func:`metric_window`: t >=
    transient_s, or per step for Figs. 5, 7; on the page only if both runs are present).
    ``scale`` multiplies the stored SI value for display (e.g. rad -> deg).
    """

    letter: str
    title: str
    kind: str
    ylabel: str = ""
    signal: str = ""
    reference: str = ""
    scale: float = 1.0
    #: > 0: the y-axis shows t >= focus_after_s (the tracking part) and an inset the first
    #: 2 * focus_after_s seconds at full scale (the start sets the scale otherwise).
    focus_after_s: float = 0.0
    #: Our addition, not a panel of the paper (said in its title).
    ours: bool = False

    def needs(self) -> tuple[str, ...]:
        if self.kind in ("time", "difference"):
            return ("t", self.signal) + ((self.reference,) if self.reference else ())
        if self.kind == "xy":
            return ("x", "y")
        return ("x", "y", "depth")


@dataclass(frozen=True)
class FigureSpec:
    """A paper figure: its scenario, the controllers it compares and its panels.

    ``caption`` is the paper's caption with ``{p}`` for the uncertainty
    percentage (filled from :mod:`aurv_drake.model.paper`).  ``compares_anfsmc``: the paper's text
    compares this figure with ANFSMC (Figs. 6, 8, 9; Figs. 5 and 7 show the proposed controller alone).
    """

    number: int
    scenario: str
    caption: str
    panels: tuple[Panel, ...]
    controllers: tuple[str, ...]
    compares_anfsmc: bool = False

    @property
    def id(self) -> str:
        return f"fig{self.number}"


#: Every figure draws every controller of the study (one colour each, :data:`CONTROLLER_STYLES`).
_ALL = ("proposed", "proposed_corrected", "paper_gain", "anfsmc")
_VERTICAL_PANELS = lambda a, b, c, d, focus=0.0: (  # noqa: E731
    Panel("a", a, "time", "depth $z$ [m]", "depth", "desired_depth"),
    Panel("b", b, "time", "stern-plane angle $\\delta_s$ [deg]", "stern_angle", scale=_DEG, focus_after_s=focus),
    Panel("c", c, "time", "pitch rate $q$ [deg/s]", "pitch_rate", scale=_DEG, focus_after_s=focus),
    Panel("d", d, "time", "depth error $z - z_D$ [m]", "depth_error"),
)
#: The difference panels (ours): |e| of these controllers minus |e| of the baseline, on the former's time grid.
DIFFERENCE_CONTROLLERS = ("proposed", "proposed_corrected")
DIFFERENCE_BASELINE = "anfsmc"
_DIFFERENCE_YLABEL = "$|e_{{ours}}| - |e_{{ANFSMC}}|$ [{unit}]"
_difference_panel = lambda letter, what, signal, scale=1.0, unit="m": Panel(  # noqa: E731
    letter, f"{what}: difference to ANFSMC", "difference", _DIFFERENCE_YLABEL.format(unit=unit), signal,
    scale=scale, ours=True)
#: Seconds of the Fig. 6 start (the dive from the surface) left out of the y-scale of panels b and c.
FIG6_FOCUS_S = 40.0

#: The paper's Figs. 5-9 (captions and panel titles as printed).
FIGURES: dict[str, FigureSpec] = {spec.id: spec for spec in (
    FigureSpec(5, "fig5_depth_steps", "Control of depth for ±{p}% uncertainty.",
               _VERTICAL_PANELS("Tracking of Desired Depth", "Control Input", "Pitch Rate", "Error Signal")
               + (_difference_panel("e", "|depth error|", "depth_error"),),
               _ALL),
    FigureSpec(6, "fig6_depth_sine", "Path Following in Vertical Plane for ±{p}% Uncertainty.",
               _VERTICAL_PANELS("Tracking of Desired Sine Wave", "Control Input for a Sine wave",
                                "Pitch Rate for a Sine Wave", "Error Signal for a Sine wave", FIG6_FOCUS_S)
               + (_difference_panel("e", "|depth error|", "depth_error"),),
               _ALL, compares_anfsmc=True),
    FigureSpec(7, "fig7_yaw_steps", "Control of yaw for ±{p}% uncertainty.", (
        Panel("a", "Tracking of Desired Yaw", "time", "yaw $\\psi$ [deg]", "heading", "desired_heading", _DEG),
        Panel("b", "Control Input", "time", "rudder angle $\\delta_r$ [deg]", "rudder_angle", scale=_DEG),
        Panel("c", "Yaw Rate", "time", "yaw rate $r$ [deg/s]", "yaw_rate", scale=_DEG),
        Panel("d", "Error Signal", "time", "yaw error $\\psi - \\psi_D$ [deg]", "heading_error", scale=_DEG),
        _difference_panel("e", "|yaw error|", "heading_error", _DEG, "deg"),
    ), _ALL),
    FigureSpec(8, "fig8_spline", "Path Following in Horizontal Plane for ±{p}% Uncertainty.", (
        Panel("a", "Tracking of Desired Spline Path", "xy"),
        Panel("b", "Control Input for a Spline Path", "time", "rudder angle $\\delta_r$ [deg]", "rudder_angle",
              scale=_DEG),
        Panel("c", "x-axis path error for spline path", "time", "$x_{f/t}$ (along-track) [m]", "along_track_error"),
        Panel("d", "y-axis path error for spline path", "time", "$y_{f/t}$ (cross-track) [m]", "cross_track_error"),
        _difference_panel("e", "|cross-track error|", "cross_track_error"),
    ), _ALL, compares_anfsmc=True),
    FigureSpec(9, "fig9_circle_3d", "3D Path Following for Circular Path for ±{p}% Uncertainty.", (
        Panel("a", "3D Plane Path Following", "xyz"),
        Panel("b", "Rudder Angle", "time", "rudder angle $\\delta_r$ [deg]", "rudder_angle", scale=_DEG),
        Panel("c", "Stern Angle", "time", "stern-plane angle $\\delta_s$ [deg]", "stern_angle", scale=_DEG),
        Panel("d", "Depth", "time", "depth $z$ [m]", "depth", "desired_depth", ours=True),
        _difference_panel("e", "|cross-track error|", "cross_track_error"),
    ), _ALL, compares_anfsmc=True),
)}


def missing_signals(series: Mapping, figure: str) -> list[str]:
    """``"scenario/controller/signal"`` entries a figure needs but ``series`` lacks."""
    spec = FIGURES[figure]
    runs = series.get(spec.scenario, {})
    missing = []
    for controller in spec.controllers:
        signals = runs.get(controller)
        if signals is None:
            missing.append(f"{spec.scenario}/{controller}")
            continue
        for panel in spec.panels:
            for name in panel.needs():
                entry = f"{spec.scenario}/{controller}/{name}"
                if name not in signals and entry not in missing:
                    missing.append(entry)
    return missing


def _style(controller: str) -> dict:
    style = CONTROLLER_STYLES.get(controller, {"label": controller, "color": None, "linestyle": "-"})
    return dict(style, linewidth=1.4)


#: Time-series lines that differ from :func:`_style`: ANFSMC chatters, so thin and translucent, under the others.
SERIES_STYLES = {"anfsmc": {"linewidth": 0.9, "alpha": 0.75}}


#: Font sizes [pt] of the report's figures.  The panels are drawn at about the size they are shown
#: (a half-width panel of the 1,400 px page is shown ~1.3 px per pt), so 8 pt is ~10 px on screen.
#: Axis labels are 10 pt: their mathtext subscripts ($\delta_s$) are set at 70 %, 7 pt (~9 px).
FONT_SIZES = {"font.size": 9.0, "axes.titlesize": 9.5, "axes.labelsize": 10.0, "xtick.labelsize": 8.5,
              "ytick.labelsize": 8.5, "legend.fontsize": 8.0}
#: The SVG output settings of the report's figures: text kept as text (the page's fonts), ids from a fixed
#: salt (not random).
SVG_SETTINGS = {"svg.fonttype": "none", "svg.hashsalt": "aurv-drake"}


def report_style():
    """The complete matplotlib settings of the report's figures, as a context: matplotlib's defaults
    (``rcdefaults``, whatever the process set before) with :data:`FONT_SIZES` and :data:`SVG_SETTINGS`.

    Draw *and* save each figure inside it (:func:`panel_figure`, :func:`figure_to_svg` and the other
    figure functions here do): matplotlib reads some settings only when the figure is saved (the tick
    locators' spacing reads ``ytick.labelsize``, lazily created ticks their label size), so a figure
    saved outside would depend on the process's global settings, e.g. those another figure set
    (:func:`study.montecarlo.figures.pyplot`) or a forked worker inherited.  Nothing set inside leaks out.
    """
    import matplotlib.style

    return matplotlib.style.context({**FONT_SIZES, **SVG_SETTINGS}, after_reset=True)


#: Size of a half-width panel [in] (shown ~570 px wide on the 1,400 px page).
PANEL_SIZE = (6.0, 3.9)
#: Draw order of the controllers: the chattering ANFSMC first (underneath), ours last (on top).
_DRAW_ORDER = ("anfsmc", "lqr", "paper_gain", "proposed_corrected", "proposed")


def _draw_order(controllers: Sequence[str]) -> list[str]:
    return sorted(controllers, key=lambda c: _DRAW_ORDER.index(c) if c in _DRAW_ORDER else -1)


def _desired_path(runs: Mapping, controllers: Sequence[str], three_d: bool):
    """(x, y, depth) of the desired path: the ``path`` entry, else the path
    points logged by the first run (with its desired depth in 3D)."""
    path = runs.get(PATH_ENTRY)
    if path is not None:
        return path["x"], path["y"], path.get("z")
    for controller in controllers:
        run = runs.get(controller, {})
        if "path_x" in run and "path_y" in run:
            depth = run.get("desired_depth") if three_d else None
            return run["path_x"], run["path_y"], depth
    return None


def _reached(desired, runs: Mapping, present: Sequence[str]):
    """The part of the desired plan-view path the vehicles reached (up to the path point nearest
    to the farthest vehicle end), so the axes are not set by path the runs never got to."""
    x, y = np.asarray(desired[0], dtype=float), np.asarray(desired[1], dtype=float)
    last = 0
    for controller in present:
        run = runs[controller]
        end = np.array([run["x"][-1], run["y"][-1]])
        last = max(last, int(np.argmin(np.hypot(x - end[0], y - end[1]))))
    last = min(x.size, last + 2)
    return x[:last], y[:last]


def _time_panel(axes, runs, present, panel) -> None:
    if panel.reference:
        for controller in present:
            if panel.reference in runs[controller]:
                run = runs[controller]
                axes.plot(run["t"], panel.scale * np.asarray(run[panel.reference]), zorder=5, **_REFERENCE_STYLE)
                break
    for controller in _draw_order(present):
        run = runs[controller]
        if panel.signal in run:
            style = dict(_style(controller), **SERIES_STYLES.get(controller, {}))
            axes.plot(run["t"], panel.scale * np.asarray(run[panel.signal]), **style)
    axes.set_xlabel("time t [s]")
    axes.set_ylabel(panel.ylabel)
    if panel.signal.endswith("error"):
        axes.axhline(0.0, color="0.6", linewidth=0.6)
    if panel.focus_after_s > 0:
        _focus(axes, runs, present, panel)


def _focus(axes, runs, present, panel) -> None:
    """y-limits from t >= focus_after_s; an inset with the start at full scale."""
    later = [panel.scale * np.asarray(runs[c][panel.signal])[np.asarray(runs[c]["t"]) >= panel.focus_after_s]
             for c in present if panel.signal in runs[c]]
    later = np.concatenate([v for v in later if v.size]) if later else np.array([])
    if later.size:
        low, high = float(np.min(later)), float(np.max(later))
        pad = 0.15 * max(high - low, 1e-6)
        axes.set_ylim(low - pad, high + pad)
    inset = axes.inset_axes(_free_corner(axes))
    for controller in _draw_order(present):
        run = runs[controller]
        if panel.signal in run:
            t = np.asarray(run["t"])
            keep = t <= 2 * panel.focus_after_s
            style = _style(controller)
            style.update(linewidth=0.9, label=None)
            inset.plot(t[keep], panel.scale * np.asarray(run[panel.signal])[keep], **style)
    inset.set_title(f"first {2 * panel.focus_after_s:g} s, full scale", fontsize=8, pad=2)
    inset.tick_params(labelsize=8)
    inset.grid(True, linewidth=0.3, alpha=0.5)


#: Corners an inset of :func:`_focus` may take (axes fraction: x0, y0, width, height), first choice
#: first, and the margin [axes fraction] around it its title and tick labels take.
INSET_CORNERS = ((0.60, 0.50, 0.38, 0.34), (0.12, 0.50, 0.38, 0.34), (0.60, 0.12, 0.38, 0.34),
                 (0.12, 0.12, 0.38, 0.34))
INSET_MARGIN = 0.09


def _points_under(axes, box) -> int:
    """How many points of the lines drawn on ``axes`` fall in ``box`` (axes fraction) with its margin."""
    axes.get_xlim(), axes.get_ylim()            # settle the autoscaled limits first
    x0, y0, width, height = box
    count = 0
    for line in axes.get_lines():
        if line.get_transform() != axes.transData:      # e.g. a zero line, drawn in axes fraction along x
            continue
        xy = np.column_stack([np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float)])
        if not xy.size:
            continue
        u, v = axes.transLimits.transform(xy).T
        count += int(np.count_nonzero((u >= x0 - INSET_MARGIN) & (u <= x0 + width + 0.02)
                                      & (v >= y0 - INSET_MARGIN) & (v <= y0 + height + INSET_MARGIN)))
    return count


#: The inset's place when every corner covers curves: the top, with the y-range raised so that the
#: curves stay below :data:`INSET_HEADROOM_BELOW` (axes fraction).
INSET_TOP = (0.60, 0.62, 0.38, 0.28)
INSET_HEADROOM_BELOW = 0.52


def _free_corner(axes):
    """A corner of :data:`INSET_CORNERS` that covers no point of the curves (the first such); if every
    corner covers some, :data:`INSET_TOP` with the y-axis raised to leave the top of the axes free."""
    for box in INSET_CORNERS:
        if _points_under(axes, box) == 0:
            return box
    low, high = axes.get_ylim()
    axes.set_ylim(low, low + (high - low) / INSET_HEADROOM_BELOW)
    return INSET_TOP


def _scenario_spec(scenario: str):
    from aurv_drake.loops.scenarios import default_scenarios

    return default_scenarios().get(scenario)


def _transient_s(scenario: str) -> float:
    """The scenario's transient window [s] (the metrics "after the transient" start there); 0 if unknown."""
    scenario_spec = _scenario_spec(scenario)
    return float(scenario_spec.transient_s) if scenario_spec is not None else 0.0


def metric_window(scenario: str, end: float = math.inf) -> tuple[tuple[float, float], ...]:
    """The window the scenario's after-transient metrics read (``iae_after_transient`` etc.), as the
    intervals [t0, t1) of :func:`aurv_drake.loops.metrics.after_transient_intervals` cut at ``end``
    (the end of the run drawn): t >= transient_s (Figs. 6, 8, 9), or per step [start + transient_s,
    next start) (Figs. 5, 7).  Empty intervals are dropped; ``((0, end),)`` for an unknown scenario."""
    from aurv_drake.loops.metrics import after_transient_intervals

    scenario_spec = _scenario_spec(scenario)
    intervals = after_transient_intervals(scenario_spec) if scenario_spec is not None else ((0.0, math.inf),)
    return tuple((float(a), float(min(b, end))) for a, b in intervals if a < min(b, end))


def window_text(window: Sequence[tuple[float, float]]) -> str:
    """"t ≥ 200 s" (one interval to the end of the run), else "t in 60-200, 260-400, 460-600 s"."""
    if len(window) == 1:
        return f"t ≥ {window[0][0]:g} s"
    return "t in " + ", ".join(f"{a:g}–{b:g}" for a, b in window) + " s"


def _difference_series(runs, panel):
    """``[(controller, t, |e_controller| - |e_baseline|), ...]``, the baseline interpolated onto each
    controller's time grid; ``KeyError`` unless the baseline and at least one controller carry the signal."""
    baseline = runs.get(DIFFERENCE_BASELINE) or {}
    if panel.signal not in baseline or "t" not in baseline:
        raise KeyError(f"the difference panel needs the {DIFFERENCE_BASELINE!r} run's {panel.signal!r}")
    base_t = np.asarray(baseline["t"], dtype=float)
    base_e = np.abs(panel.scale * np.asarray(baseline[panel.signal], dtype=float))
    out = []
    for controller in DIFFERENCE_CONTROLLERS:
        run = runs.get(controller) or {}
        if panel.signal not in run or "t" not in run:
            continue
        t = np.asarray(run["t"], dtype=float)
        inside = (t >= base_t[0]) & (t <= base_t[-1])        # no extrapolation beyond the baseline's run
        t = t[inside]
        e = np.abs(panel.scale * np.asarray(run[panel.signal], dtype=float))[inside]
        out.append((controller, t, e - np.interp(t, base_t, base_e)))
    if not out:
        raise KeyError(f"the difference panel needs a run of {DIFFERENCE_CONTROLLERS} with {panel.signal!r}")
    return out


def _as_window(after) -> tuple[tuple[float, float], ...]:
    if isinstance(after, (int, float)):
        return ((float(after), math.inf),)
    return tuple((float(a), float(b)) for a, b in after)


def difference_iae(t, difference, after) -> float:
    """∫ difference dt over the window (trapezoids, :func:`aurv_drake.loops.metrics.integral`): the IAE
    of ours minus the IAE of the baseline there.  ``after``: a time (the window t >= after) or the
    intervals of :func:`metric_window`."""
    from aurv_drake.loops.metrics import integral

    t, difference = np.asarray(t, dtype=float), np.asarray(difference, dtype=float)
    return float(integral(t, difference, _as_window(after))) if t.size > 1 else 0.0


def _in_window(t, window, lead: float = 0.0) -> np.ndarray:
    """Samples in the union of [t0 - lead, t1) (the last interval closed: it ends with the run)."""
    t = np.asarray(t, dtype=float)
    keep = np.zeros(t.shape, dtype=bool)
    for k, (a, b) in enumerate(window):
        keep |= (t >= a - lead) & ((t <= b) if k == len(window) - 1 else (t < b))
    return keep


def _gapped(t, d, keep):
    """``t[keep], d[keep]`` with a NaN where the kept samples jump (the line breaks between windows)."""
    t, d = np.asarray(t, dtype=float)[keep], np.asarray(d, dtype=float)[keep]
    index = np.flatnonzero(keep)
    breaks = np.flatnonzero(np.diff(index) > 1) + 1
    return np.insert(t, breaks, np.nan), np.insert(d, breaks, np.nan)


#: A difference panel draws each window of the metrics from this fraction of the scenario's transient
#: after the window's step start on (Figs. 6, 8, 9: from DIFFERENCE_FROM x transient_s).
DIFFERENCE_FROM = 0.8


def _difference_panel_draw(axes, runs, panel, scenario: str) -> None:
    """|e| of ours minus |e| of ANFSMC against t; below zero ours is closer.  The y-scale is set by the
    window the after-transient metrics read (:func:`metric_window`, shaded); the number is the window's
    ∫(|e_ours| - |e_ANFSMC|) dt of each run (the difference of their IAE after the transient)."""
    try:
        differences = _difference_series(runs, panel)
    except KeyError:
        # A run is absent (e.g. aborted): no curve, a note why (a KeyError here would stop a strict
        # report, which draws the figure's other panels with the runs present).
        absent = [c for c in (DIFFERENCE_BASELINE,) + DIFFERENCE_CONTROLLERS
                  if panel.signal not in (runs.get(c) or {})]
        axes.text(0.5, 0.5, "not drawn: needs the proposed and the ANFSMC runs\n(absent: "
                  + ", ".join(CONTROLLER_STYLES.get(c, {}).get("label", c) for c in absent) + ")",
                  transform=axes.transAxes, ha="center", va="center", color="0.3")
        axes.set_xticks([])
        axes.set_yticks([])
        return
    transient = _transient_s(scenario)
    end = max(float(t[-1]) for _, t, _ in differences if t.size)
    window = metric_window(scenario, end)
    unit = panel.ylabel.rsplit("[", 1)[-1].rstrip("]") if panel.ylabel.endswith("]") else ""
    for k, (a, b) in enumerate(window):
        axes.axvspan(a, b, color="0.85", alpha=0.5, linewidth=0,
                     label=f"the metrics' window, {window_text(window)} (sets the y-scale)".replace("t in ", "")
                     if k == 0 else None)
    axes.axhline(0.0, color="0.3", linewidth=0.8)
    inside = []
    lead = (1.0 - DIFFERENCE_FROM) * transient
    for controller, t, d in sorted(differences, key=lambda item: -DIFFERENCE_CONTROLLERS.index(item[0])):
        style = _style(controller)
        style["label"] = f"{style['label']} − ANFSMC"
        keep = _in_window(t, window)
        if np.count_nonzero(keep) > 1:
            inside.append(d[keep])
            # The integral over the metrics' own (uncut) intervals: the last one is open to the end of the
            # run, as in results.json (cut at the run's end, its half-open end would drop the last step).
            style["label"] += (f": ∫Δ dt = {difference_iae(t, d, metric_window(scenario)):+.3g} {unit}·s, "
                               f"mean Δ = {float(np.mean(d[keep])):+.3g} {unit} "
                               + (f"for {window_text(window)}" if len(window) == 1 else "in the window"))
        # Drawn in the window and DIFFERENCE_FROM x the transient before each of its intervals: in the
        # transients the curves leave the window's y-scale (and would only add clipped points to the
        # page's SVG, which has a budget).
        axes.plot(*_gapped(t, d, _in_window(t, window, lead)), **style)
    if inside:
        values = np.concatenate(inside)
        low, high = min(float(values.min()), 0.0), max(float(values.max()), 0.0)
        pad = 0.15 * max(high - low, 1e-9)
        axes.set_ylim(low - pad, high + pad)
    if window:
        axes.set_xlim(window[0][0] - lead, end)
    axes.text(0.99, 0.97, "below 0: ours has the smaller error", transform=axes.transAxes, fontsize=8,
              va="top", ha="right", color="0.3")
    axes.set_xlabel("time t [s]")
    axes.set_ylabel(panel.ylabel)


def _xy_panel(fig, axes, runs, present) -> None:
    desired = _desired_path(runs, present, three_d=False)
    for controller in _draw_order(present):
        run = runs[controller]
        axes.plot(run["x"], run["y"], **_style(controller))
    if desired is not None:
        dx, dy = _reached(desired, runs, present)
        axes.plot(dx, dy, zorder=5, **dict(_REFERENCE_STYLE, linewidth=1.4, linestyle="--"))
    _start_end_markers(axes, runs, present)
    axes.set_xlabel("x (north) [m]")
    axes.set_ylabel("y (east) [m]")
    axes.set_aspect("equal", adjustable="datalim")
    # Inset: the approach (the first tenth of the run), where the tracks differ.
    first = [c for c in present if np.asarray(runs[c]["t"]).size > 2]
    if not first:
        return
    xs, ys = [], []
    for controller in first:
        run = runs[controller]
        n = max(3, np.asarray(run["t"]).size // 10)
        xs.append(np.asarray(run["x"])[:n])
        ys.append(np.asarray(run["y"])[:n])
    xs, ys = np.concatenate(xs), np.concatenate(ys)
    span = max(float(np.ptp(xs)), float(np.ptp(ys)), 1.0)
    cx, cy = 0.5 * (xs.min() + xs.max()), 0.5 * (ys.min() + ys.max())
    inset = axes.inset_axes((0.52, 0.06, 0.45, 0.45))
    for controller in _draw_order(present):
        run = runs[controller]
        inset.plot(run["x"], run["y"], **dict(_style(controller), label=None))
    if desired is not None:
        inset.plot(desired[0], desired[1], zorder=5, **dict(_REFERENCE_STYLE, label=None, linestyle="--"))
    _start_end_markers(inset, runs, present, legend=False)
    inset.set_xlim(cx - 0.6 * span, cx + 0.6 * span)
    inset.set_ylim(cy - 0.6 * span, cy + 0.6 * span)
    inset.set_aspect("equal", adjustable="box")
    inset.set_title("approach (zoom)", fontsize=8, pad=2)
    inset.tick_params(labelsize=8)
    inset.grid(True, linewidth=0.3, alpha=0.5)


def _start_end_markers(axes, runs, present, legend: bool = True) -> None:
    for controller in present:
        run = runs[controller]
        colour = _style(controller)["color"]
        axes.plot(run["x"][0], run["y"][0], "o", color=colour, markersize=5, markerfacecolor="white", zorder=6)
        axes.plot(run["x"][-1], run["y"][-1], "s", color=colour, markersize=4.5, zorder=6)
    if legend:
        axes.plot([], [], "o", color="0.3", markerfacecolor="white", markersize=5, label="start")
        axes.plot([], [], "s", color="0.3", markersize=4.5, label="end")


def _xyz_panel(axes, runs, present) -> None:
    axes.computed_zorder = False          # draw order decides: the desired path goes on top
    desired = _desired_path(runs, present, three_d=True)
    for controller in _draw_order(present):
        run = runs[controller]
        axes.plot(run["x"], run["y"], run["depth"], **_style(controller))
    if desired is not None:
        depth = desired[2] if desired[2] is not None else np.zeros_like(desired[0])
        axes.plot(desired[0], desired[1], depth, **dict(_REFERENCE_STYLE, linewidth=1.6, linestyle="--"))
    axes.set_xlabel("x (north) [m]")
    axes.set_ylabel("y (east) [m]")
    axes.set_zlabel("depth $z$ [m]")
    # Depth varies by centimetres while the circle spans 200 m: show at
    # least MIN_DEPTH_SPAN of the horizontal extent so small depth errors
    # are not blown up to the full box height (panel d shows depth against time).
    low, high = axes.get_zlim()
    spans = [np.ptp(np.asarray(runs[c]["x"])) for c in present] + [np.ptp(np.asarray(runs[c]["y"])) for c in present]
    span = max(high - low, MIN_DEPTH_SPAN * max(spans))
    middle = 0.5 * (low + high)
    axes.set_zlim(middle + span / 2, middle - span / 2)   # inverted: depth grows downwards


def panel_figure(series: Mapping, figure: str, letter: str, *, size=PANEL_SIZE, dpi: int = 110,
                 title_note: str = ""):
    """A matplotlib Figure of one panel (``figure`` e.g. ``"fig5"``, ``letter`` ``"a"``).

    Controllers absent from ``series`` are skipped; raises ``KeyError`` if
    the scenario or every controller is absent.  ``title_note`` is appended
    to the panel title (e.g. the study condition).  Fonts: :data:`FONT_SIZES`.
    """
    spec = FIGURES[figure]
    panel = next((p for p in spec.panels if p.letter == letter), None)
    if panel is None:
        raise KeyError(f"{figure} has no panel {letter!r}")
    runs = series.get(spec.scenario)
    if not runs:
        raise KeyError(f"no time series for scenario {spec.scenario!r}")
    present = [c for c in spec.controllers if c in runs]
    if not present:
        raise KeyError(f"no controller of {spec.controllers} in the {spec.scenario!r} series")
    with report_style():
        if panel.kind == "xyz":
            fig = plt.figure(figsize=(size[0], size[1] * 1.3), dpi=dpi)
            axes = fig.add_subplot(projection="3d")
        else:
            fig, axes = plt.subplots(figsize=size, dpi=dpi)
        if panel.kind == "time":
            _time_panel(axes, runs, present, panel)
        elif panel.kind == "difference":
            _difference_panel_draw(axes, runs, panel, spec.scenario)
        elif panel.kind == "xy":
            _xy_panel(fig, axes, runs, present)
        else:
            _xyz_panel(axes, runs, present)
        title = f"({panel.letter}) {panel.title}" + (" (ours, not in the paper)" if panel.ours else "")
        axes.set_title(title + (f" [{title_note}]" if title_note else ""))
        axes.grid(True, linewidth=0.4, alpha=0.6)
        if panel.kind in ("time", "difference"):
            axes.ticklabel_format(axis="y", useOffset=False)
        _legend(axes, outside=panel.kind != "xyz", ncol=1 if panel.kind == "difference" else 3)
        fig.tight_layout()
    return fig


def _legend(axes, outside: bool = False, ncol: int = 3) -> None:
    """The legend in the order of the figures everywhere: desired, then the controllers in table order;
    ``outside``: under the axes, where it hides no curve."""
    handles, labels = axes.get_legend_handles_labels()
    order = [_REFERENCE_STYLE["label"]] + [s["label"] for s in CONTROLLER_STYLES.values()] + ["start", "end"]
    pairs = sorted(zip(handles, labels), key=lambda p: order.index(p[1]) if p[1] in order else len(order))
    if outside:
        axes.legend([h for h, _ in pairs], [l for _, l in pairs], loc="upper center", bbox_to_anchor=(0.5, -0.2),
                    ncol=ncol, frameon=False, columnspacing=1.2, handlelength=2.2)
    else:
        axes.legend([h for h, _ in pairs], [l for _, l in pairs], loc="best", framealpha=0.85)


def figure_panels(series: Mapping, figure: str, **kwargs) -> list[tuple[str, str, object]]:
    """``[(panel id e.g. "fig5a", panel title, matplotlib Figure), ...]`` of a paper figure."""
    spec = FIGURES[figure]
    return [(f"{figure}{p.letter}", p.title, panel_figure(series, figure, p.letter, **kwargs))
            for p in spec.panels]


def figure_to_png(fig, close: bool = True) -> bytes:
    """PNG bytes of a matplotlib figure (metadata stripped, so bytes are reproducible), saved in
    :func:`report_style` (draw the figure in it too)."""
    buffer = io.BytesIO()
    with report_style():
        fig.savefig(buffer, format="png", metadata={"Software": None})
    if close:
        plt.close(fig)
    return buffer.getvalue()


#: Path simplification of the report's SVG figures [px]: vertices within this distance of the line
#: through their neighbours are dropped (matplotlib's default is 1/9 px).
SVG_SIMPLIFY_PX = 1.0


def figure_to_svg(fig, close: bool = True) -> str:
    """SVG text of a matplotlib figure (text kept as text, no date), compact for the page, saved in
    :func:`report_style` (draw the figure in it too).

    Paths are simplified to :data:`SVG_SIMPLIFY_PX` and every coordinate is cut to one decimal
    (1/10 pt, below a screen pixel); the figure looks the same and weighs about 40 % less.
    """
    buffer = io.StringIO()
    with report_style(), plt.rc_context({"path.simplify_threshold": SVG_SIMPLIFY_PX}):
        fig.savefig(buffer, format="svg", metadata={"Date": None})
    if close:
        plt.close(fig)
    # Cut the numbers of the markup (coordinates), not those of the text elements (tick labels such as 0.002).
    def cut(markup: str) -> str:
        return re.sub(r"(\d\.\d)\d+", r"\1", markup)

    parts = re.split(r"(<text\b.*?</text>)", buffer.getvalue(), flags=re.S)
    return "".join(re.sub(r"<[^>]*>", lambda tag: cut(tag.group(0)), part) if k % 2 else cut(part)
                   for k, part in enumerate(parts))


# ----------------------------------------------------------------------
def _sample_groups(samples: Mapping[str, Sequence[float]]) -> list[tuple[str, np.ndarray]]:
    groups = []
    for controller, values in samples.items():
        values = np.asarray(values, dtype=float)
        values = values[np.isfinite(values)]
        if values.size:
            groups.append((controller, values))
    if not groups:
        raise ValueError("no finite samples to plot")
    return groups


def log_axis(axis) -> None:
    """A log axis with readable ticks: plain numbers at 1-2-5 steps, no crowded minor labels."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    low, high = axis.get_view_interval()
    decades = math.log10(high / low) if low > 0 and high > low else 1.0
    # 1-2-5 steps over a narrow range; only powers of ten (every second one beyond six decades) otherwise.
    subs = (1.0, 2.0, 5.0) if decades <= 2.5 else (1.0,)
    axis.set_major_locator(LogLocator(base=10.0, subs=subs, numticks=7 if decades > 6 else 12))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def ecdf_figure(samples: Mapping[str, Sequence[float]], xlabel: str, title: str = "", *,
                size=PANEL_SIZE, dpi: int = 110, log_x: bool = False):
    """Empirical CDF per controller of a Monte Carlo metric (non-finite draws dropped)."""
    with report_style():
        fig, axes = plt.subplots(figsize=size, dpi=dpi)
        for controller, values in _sample_groups(samples):
            x = np.sort(values)
            y = np.arange(1, x.size + 1) / x.size
            axes.step(x, y, where="post", **_style(controller))
        if log_x:
            axes.set_xscale("log")
            log_axis(axes.xaxis)
        axes.set_xlabel(xlabel)
        axes.set_ylabel("fraction of draws ≤ x")
        axes.set_ylim(0, 1.02)
        if title:
            axes.set_title(title)
        axes.grid(True, linewidth=0.4, alpha=0.6)
        axes.legend(loc="lower right")
        fig.tight_layout()
    return fig


def box_figure(samples: Mapping[str, Sequence[float]], ylabel: str, title: str = "", *,
               size=PANEL_SIZE, dpi: int = 110, log_y: bool = False):
    """Median (dot) and 5 %-95 % interval (bar) per controller of a Monte Carlo metric, with the draws."""
    groups = _sample_groups(samples)
    with report_style():
        fig, axes = plt.subplots(figsize=size, dpi=dpi)
        for k, (controller, values) in enumerate(groups, start=1):
            colour = _style(controller)["color"] or "#555555"
            low, mid, high = np.percentile(values, [5, 50, 95])
            jitter = np.linspace(-0.18, 0.18, values.size)
            axes.plot(k + jitter, np.sort(values), ".", color=colour, alpha=0.25, markersize=2)
            axes.errorbar([k], [mid], yerr=[[mid - low], [high - mid]], fmt="o", color=colour, capsize=4,
                          markersize=6, linewidth=1.6)
        axes.set_xticks(range(1, len(groups) + 1))
        axes.set_xticklabels([_style(c)["label"] for c, _ in groups], rotation=12)
        axes.set_xlim(0.4, len(groups) + 0.6)
        if log_y:
            axes.set_yscale("log")
            log_axis(axes.yaxis)
        axes.set_ylabel(ylabel)
        if title:
            axes.set_title(title)
        axes.grid(True, axis="y", linewidth=0.4, alpha=0.6)
        fig.tight_layout()
    return fig


# ----------------------------------------------------------------------
# Panels drawn ahead of the report (python -m study.reproduce draws them on two processes while the
# robustness section still runs; the report's notebook then only reads them).
def _timeseries_files(timeseries_path) -> dict:
    """``{condition: file}``: the primary condition's ``timeseries.npz`` and its ``timeseries_<condition>.npz``."""
    path = Path(timeseries_path)
    files = {PRIMARY_CONDITION: path} if path.exists() else {}
    for other in sorted(path.parent.glob("timeseries_*.npz")):
        files[other.stem[len("timeseries_"):]] = other
    return files


def _digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def draw_panels(timeseries_path, out_path, processes: int = 2):
    """Draw every panel of Figs. 5-9 from the time series of every condition (``timeseries_path`` and its
    ``timeseries_<condition>.npz`` siblings) on ``processes`` forked processes, into the JSON file
    ``out_path`` that :meth:`study.report.base.ReportData.load` reads (``panels=``): the same SVG
    :meth:`~study.report.base.ReportData.panel_svg` draws, with a digest of each time series file."""
    import json
    from pathlib import Path

    from study.background import map_forked
    from study.report.timeseries import PRIMARY_CONDITION

    files = _timeseries_files(timeseries_path)
    series = {condition: load_timeseries(path).series for condition, path in files.items()}
    keys = [(figure, panel.letter, condition, "" if condition == PRIMARY_CONDITION else condition)
            for condition in series for figure, spec in FIGURES.items() for panel in spec.panels]

    def draw(key):
        figure, letter, condition, note = key
        try:
            return [*key, figure_to_svg(panel_figure(series[condition], figure, letter, title_note=note))]
        except KeyError:            # series absent: the report says so where it draws the panel
            return None

    drawn = [entry for entry in map_forked(draw, keys, processes) if entry is not None]
    payload = {"digests": {condition: _digest(path) for condition, path in files.items()}, "panels": drawn}
    Path(out_path).write_text(json.dumps(payload))
    return Path(out_path)


def load_panels(path, files: Mapping) -> dict:
    """``{(figure, letter, condition, note): SVG bytes}`` of :func:`draw_panels`'s file ``path`` if it was
    drawn from exactly these time series ``files`` (``{condition: path}``, compared by digest), else {}."""
    try:
        payload = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}
    digests = payload.get("digests", {})
    if set(digests) != set(files) or any(digests[c] != _digest(p) for c, p in files.items()):
        return {}
    return {tuple(entry[:4]): entry[4].encode() for entry in payload.get("panels", [])}
