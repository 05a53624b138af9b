"""Figures that show the deciding difference (issue 26 item 3): the difference panels of Figs. 5-9 mark
the window the after-transient metrics read and give its integral as results.json's IAE difference; Fig. R6
shows every disturbance run's success or failure, with the counts of results.json."""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

REPORT = Path(__file__).resolve().parents[1] / "report"


@pytest.fixture(scope="module")
def results():
    return json.loads((REPORT / "results.json").read_text())


@pytest.fixture(scope="module")
def primary_series():
    from study.report.figures import load_timeseries
    return load_timeseries(REPORT / "timeseries.npz").series


def _intervals(scenario: str, end: float):
    from aurv_drake.loops.metrics import after_transient_intervals
    from aurv_drake.loops.scenarios import default_scenarios
    return [(a, min(b, end)) for a, b in after_transient_intervals(default_scenarios()[scenario]) if a < min(b, end)]


def test_metric_window_is_the_metrics_window():
    from study.report.figures import metric_window, window_text
    assert metric_window("fig5_depth_steps", 600.0) == ((60.0, 200.0), (260.0, 400.0), (460.0, 600.0))
    assert metric_window("fig7_yaw_steps", 600.0) == tuple(_intervals("fig7_yaw_steps", 600.0))
    assert metric_window("fig6_depth_sine", 600.0) == ((200.0, 600.0),)
    assert metric_window("fig9_circle_3d") == ((150.0, math.inf),)
    assert window_text(((200.0, 600.0),)) == "t ≥ 200 s"
    assert window_text(metric_window("fig5_depth_steps", 600.0)) == "t in 60–200, 260–400, 460–600 s"


@pytest.mark.parametrize("figure", ["fig5", "fig6", "fig7", "fig9"])
def test_difference_panel_marks_the_metrics_window_and_gives_the_iae_difference(figure, results, primary_series):
    """Drawn from the committed run (primary condition, both runs present): one shaded span per interval of
    the metrics' window, and the legend's ∫Δ dt equal to iae_after_transient(ours) - (ANFSMC) of results.json."""
    import matplotlib.pyplot as plt
    from study.report.base import PRIMARY_CONDITION
    from study.report.figures import CONTROLLER_STYLES, FIGURES, difference_iae, metric_window, panel_figure

    spec = FIGURES[figure]
    panel = next(p for p in spec.panels if p.kind == "difference")
    runs = primary_series[spec.scenario]
    metrics = results["scenarios"][PRIMARY_CONDITION][spec.scenario]
    assert "anfsmc" in runs and "proposed" in runs and not metrics["anfsmc"].get("failed")
    fig = panel_figure(primary_series, figure, panel.letter)
    axes = fig.axes[0]
    end = float(np.asarray(runs["proposed"]["t"])[-1])
    spans = [(p.get_x(), p.get_x() + p.get_width()) for p in axes.patches]
    assert np.allclose(spans, _intervals(spec.scenario, end)), spans
    assert spans == [tuple(w) for w in metric_window(spec.scenario, end)]
    scale = 180.0 / math.pi if panel.ylabel.endswith("[deg]") else 1.0
    for controller in ("proposed", "proposed_corrected"):
        label = next(line.get_label() for line in axes.get_lines()
                     if line.get_label().startswith(CONTROLLER_STYLES[controller]["label"] + " − ANFSMC"))
        shown = float(re.search(r"∫Δ dt = ([-+0-9.e]+)", label).group(1))
        expected = scale * (metrics[controller]["iae_after_transient"] - metrics["anfsmc"]["iae_after_transient"])
        assert shown == pytest.approx(expected, rel=5e-3, abs=1e-6), (controller, label)
        # The unrounded integral over the saved series is results.json's difference.
        t = np.asarray(runs[controller]["t"])
        d = (np.abs(scale * np.asarray(runs[controller][panel.signal]))
             - np.interp(t, runs["anfsmc"]["t"], np.abs(scale * np.asarray(runs["anfsmc"][panel.signal]))))
        assert difference_iae(t, d, metric_window(spec.scenario)) == pytest.approx(expected, rel=1e-5, abs=1e-8)
    # The y-scale holds every value in the window.
    low, high = axes.get_ylim()
    for line in axes.get_lines():
        x, y = np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float)
        inside = np.zeros(x.shape, bool)
        for a, b in spans:
            inside |= (x >= a) & (x <= b)
        assert np.all((y[inside] >= low) & (y[inside] <= high))
    plt.close(fig)


def test_step_difference_panel_breaks_its_line_between_windows():
    import matplotlib.pyplot as plt
    from study.report.figures import DIFFERENCE_FROM, panel_figure

    t = np.linspace(0.0, 600.0, 1201)
    runs = {"proposed": {"t": t, "heading_error": 0.01 + 0.0 * t},
            "anfsmc": {"t": t, "heading_error": 0.02 + 0.0 * t}}
    fig = panel_figure({"fig7_yaw_steps": runs}, "fig7", "e")
    axes = fig.axes[0]
    line = next(line for line in axes.get_lines() if "∫Δ dt" in line.get_label())
    x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
    lead = (1.0 - DIFFERENCE_FROM) * 60.0
    assert np.count_nonzero(np.isnan(x)) == 2                  # three windows: two breaks
    drawn = x[~np.isnan(x)]
    assert drawn.min() == pytest.approx(60.0 - lead) and drawn.max() == 600.0
    assert not np.any((drawn >= 200.0) & (drawn < 260.0 - lead))  # the transient after a step is left out
    assert np.allclose(y[~np.isnan(y)], np.degrees(-0.01))
    # ∫Δ dt over the metrics' half-open windows [t0, t1) on the 0.5 s grid: 139.5 s in each of the first
    # two steps, 140 s in the last (open to the end of the run): -0.01 rad x 419 s, in deg·s.
    assert f"{np.degrees(-0.01) * 419.0:+.3g} deg·s" in line.get_label()
    plt.close(fig)


def test_page_draws_difference_panels_of_figs_5_and_7_in_the_primary_condition_only(results):
    from study.report.base import PRIMARY_CONDITION, ReportData
    from study.report.format import num
    from study.report.panels import scenario_figure_html

    report = ReportData.load(REPORT / "results.json", strict=False)
    for figure, scenario in (("fig5", "fig5_depth_steps"), ("fig7", "fig7_yaw_steps")):
        html = scenario_figure_html(report, figure)
        assert f'id="{figure}e"' in html and f'id="{figure}e-' not in html
        caption = html[html.index(f'id="{figure}e"'):]
        caption = caption[:caption.index("</figure>")]
        assert "t in 60–200, 260–400, 460–600 s" in caption
        metrics = results["scenarios"][PRIMARY_CONDITION][scenario]
        difference = metrics["proposed"]["iae_after_transient"] - metrics["anfsmc"]["iae_after_transient"]
        assert num(difference).replace("-", "−") in caption.replace("-", "−")
        assert f"No claim compares Fig. {figure[-1]} with ANFSMC" in caption
    html = scenario_figure_html(report, "fig6")
    caption = html[html.index('id="fig6e"'):]
    assert 'href="#claim-fig6a_sine_tracking"' in caption[:caption.index("</figure>")]


def test_a_difference_panel_goes_to_the_first_condition_with_both_runs():
    """Under the primary condition when both runs are there, else under the next condition that has them
    (once per figure), else nowhere: e.g. Fig. 8, where ANFSMC aborts under both conditions (results.json)."""
    from study.report.base import PRIMARY_CONDITION
    from study.report.figures import DIFFERENCE_BASELINE, FIGURES
    from study.report.panels import _difference_condition

    spec = FIGURES["fig8"]
    panel = next(p for p in spec.panels if p.kind == "difference")
    both = {"proposed": {panel.signal: [0.0]}, DIFFERENCE_BASELINE: {panel.signal: [0.0]}}
    ours_only = {"proposed": {panel.signal: [0.0]}}

    class Report:
        conditions = (PRIMARY_CONDITION, "realistic")

        def __init__(self, primary, realistic):
            self.series = {PRIMARY_CONDITION: {spec.scenario: primary}, "realistic": {spec.scenario: realistic}}

        def series_for(self, condition):
            return self.series[condition]

    assert _difference_condition(Report(both, both), spec, panel) == PRIMARY_CONDITION
    assert _difference_condition(Report(ours_only, both), spec, panel) == "realistic"
    assert _difference_condition(Report(ours_only, ours_only), spec, panel) is None


# ---------------------------------------------------------------------------------------------- Fig. R6
def _expected_counts(section):
    return {case: {"success": sum(bool(r["success"]) for r in entry["controllers"].values()),
                   "failure": sum(not r["success"] for r in entry["controllers"].values())}
            for case, entry in section["cases"].items()}


def _outcome_gids(fig):
    found = {}
    axes = fig.axes[0]
    for artist in list(axes.get_lines()) + list(axes.texts):
        gid = artist.get_gid()
        if gid and gid.startswith("outcome:"):
            _, case, controller, outcome = gid.split(":")
            found[(case, controller)] = (outcome, artist)
    return found


def test_r6_shows_every_runs_outcome_with_the_counts_of_results_json(results, tmp_path):
    import matplotlib.pyplot as plt
    from PIL import Image
    from study.montecarlo.figures import disturbance_figure, disturbance_plot

    section = results["robustness"]["disturbances"]
    expected = _expected_counts(section)
    assert sum(c["failure"] for c in expected.values()) > 0          # the committed run has failures to show
    fig = disturbance_plot(section, {})
    found = _outcome_gids(fig)
    assert set(found) == {(case, c) for case, entry in section["cases"].items() for c in entry["controllers"]}
    for case, counts in expected.items():
        outcomes = [o for (k, _), (o, _) in found.items() if k == case]
        assert outcomes.count("success") == counts["success"] and len(outcomes) - counts["success"] == counts["failure"]
    for (case, controller), (outcome, artist) in found.items():
        run = section["cases"][case]["controllers"][controller]
        if not run["completed"]:
            assert outcome == "aborted" and artist.get_text() == "×"
        else:
            assert outcome == ("success" if run["success"] else "outside")
            filled = artist.get_markerfacecolor() != "white"
            assert filled == run["success"]
            assert artist.get_ydata()[0] == run["cross_track_rms_after_transient_m"]
    ticks = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    for case, tick in zip(section["cases"], ticks):
        assert tick.endswith(f"{expected[case]['success']} of {len(section['cases'][case]['controllers'])} succeed")
    assert section["success_bounds"].replace("<=", "≤") in fig.texts[-1].get_text() or any(
        section["success_bounds"].replace("<=", "≤") in t.get_text() for t in fig.texts)
    plt.close(fig)
    # The file carries the counts it shows.
    path = disturbance_figure(section, {}, tmp_path / "r6.png")
    with Image.open(path) as image:
        assert json.loads(image.text["outcomes"]) == expected


def test_r6_marks_a_completed_run_outside_the_bounds_as_a_failure():
    import matplotlib.pyplot as plt
    from study.montecarlo.figures import disturbance_plot, outcome_counts
    from study.report.labels import disturbance_outcomes, run_outcome

    def run(completed, success, rms):
        return {"completed": completed, "success": success, "failure_time_s": None if completed else 50.0,
                "cross_track_rms_after_transient_m": rms, "depth_iae": rms, "control_energy": rms}

    section = {"success_bounds": "cross-track RMS after the transient <= 2 m",
               "cases": {"none": {"controllers": {"proposed": run(True, True, 0.5), "anfsmc": run(True, False, 3.0)}},
                         "combined": {"controllers": {"proposed": run(False, False, None),
                                                      "anfsmc": run(True, True, 1.0)}}}}
    assert disturbance_outcomes(section) == {"none": {"proposed": "success", "anfsmc": "outside"},
                                             "combined": {"proposed": "aborted", "anfsmc": "success"}}
    assert outcome_counts(disturbance_outcomes(section)) == {"none": {"success": 1, "failure": 1},
                                                             "combined": {"success": 1, "failure": 1}}
    assert run_outcome({"cross_track_rms_after_transient_m": None}) == "aborted"
    fig = disturbance_plot(section, {})
    found = _outcome_gids(fig)
    assert found[("none", "anfsmc")][1].get_markerfacecolor() == "white"
    assert found[("none", "proposed")][1].get_markerfacecolor() != "white"
    assert found[("combined", "proposed")][1].get_text() == "×"
    plt.close(fig)


def test_r6_caption_names_the_failure_criterion_and_counts_from_results_json(results):
    from study.report.robustness import _disturbance_discussion, disturbance_outcome_caption

    section = results["robustness"]["disturbances"]
    caption = disturbance_outcome_caption(section)
    assert section["success_bounds"].replace("<=", "≤") in caption
    expected = _expected_counts(section)
    total = sum(len(entry["controllers"]) for entry in section["cases"].values())
    assert f"({sum(c['success'] for c in expected.values())} of {total} runs in all)" in caption
    text = _disturbance_discussion(section)
    for case, counts in expected.items():
        assert f"{counts['success']} of {len(section['cases'][case]['controllers'])} succeed" in text
