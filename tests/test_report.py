"""The report machinery: render a synthetic results.json into a temporary
directory and check the page (ids, self-containment, no NaN), the replay, and
-- if Chromium is installed -- a headless browser render without console errors.

The fixture below is made-up data; it is flagged ``synthetic`` so the page
carries a banner, and it never lands in report/.
"""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from aurv_drake.model import paper
from study.paper.claims import REQUIRED_METRICS, SUBJECTS
from study.report.figures import FIGURES, load_timeseries, missing_signals, save_timeseries, validate_timeseries
from study.report.render import ReportData, ReportError, check_self_contained, printed_tolerance, render_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FIGURE_IDS = (["fig3"] + [f"fig{n}{p}" for n in (5, 6, 7, 8) for p in "abcd"] + ["fig9a", "fig9b", "fig9c"])
TABLE_IDS = ("table2", "table3", "table4")
CONTROLLERS = ("proposed", "proposed_corrected", "paper_gain", "anfsmc")
CONDITIONS = ("paper", "realistic")

# One worker runs this module (``--dist loadgroup``), so the rendered report below is built once, not once per worker.
pytestmark = pytest.mark.xdist_group("rendered_report")


# ----------------------------------------------------------------------
# Synthetic fixture
def _perturb(value, rng, size=2e-5):
    array = np.asarray(value, dtype=float)
    return (array + rng.uniform(-size, size, array.shape)).tolist()


def synthetic_results() -> dict:
    """A results.json with every section, numbers near the paper's (made up)."""
    rng = np.random.default_rng(0)
    linearization, synthesis = {}, {}
    for plane, printed, table, names in (("vertical", paper.VERTICAL, paper.TABLE2, ("Zwdot", "Mqdot")),
                                         ("horizontal", paper.HORIZONTAL, paper.TABLE3, ("Yvdot", "Nrdot"))):
        signs = ((1, 0), (1, 1), (0, 0), (0, 1))
        vertices = [{"parameters": {names[0]: table[names[0]][a], names[1]: table[names[1]][b]},
                     "H": _perturb(v["H"], rng), "G": _perturb(v["G"], rng)}
                    for v, (a, b) in zip(printed["vertices"], signs)]
        linearization[plane] = {"equilibrium": printed["equilibrium"].tolist(), "H": _perturb(printed["H"], rng),
                                "G": _perturb(printed["G"], rng), "C": printed["C"].tolist(), "vertices": vertices}
        n = len(printed["G"])
        design = {"K": (printed["K"] * 1.3).tolist(), "P": np.eye(n).tolist(), "solver": "Clarabel",
                  "seconds": 0.05, "Q": np.eye(n).tolist(), "R": [[2.0]],
                  "certificate": {"P_min_eig": 0.5, "lyapunov_max_eig": [-0.1] * 4,
                                  "closed_loop_max_real": [-0.2] * 4}}
        audit = {"K": printed["K"].tolist(), "K_recomputed": (printed["K"] + 1e-4).tolist(),
                 "P_eigenvalues": [1.0] * n, "common_lyapunov": plane == "vertical",
                 "closed_loop_max_real": {"nominal": -0.3, "vertices": [-0.25, -0.2, -0.3, -0.1]}}
        if plane == "horizontal":
            audit["cascade_stable_K_psi_range"] = [0.25, None]        # unbounded above
            audit["cascade_K_psi_unbounded_above"] = True
        synthesis[plane] = {"drake": design, "cvxpy": dict(design, solver="CLARABEL", seconds=0.08),
                            "paper": audit, "max_uncertainty_percent": 42.0,
                            "paper_gain_max_uncertainty_percent": 12.5}
    def condition_scenarios(scale: float) -> dict:
        scenarios = {}
        for scenario, metrics in REQUIRED_METRICS.items():
            base = {"iae": 10.0, "ise": 5.0, "control_energy": 1.0, "max_abs_error": 2.0, "final_abs_error": 0.01,
                    "settling_time_s": 60.0, "iae_after_transient": 4.0, "max_abs_fin_rad": 0.3}
            scenarios[scenario] = {}
            for k, controller in enumerate(CONTROLLERS):
                values = {m: base.get(m, 1.0) * (1 + 0.3 * k) * scale for m in set(metrics) | set(base)}
                scenarios[scenario][controller] = dict(sorted(values.items()))
        scenarios["fig5_depth_steps"]["proposed"]["settling_time_s"] = None   # "never" is rendered
        scenarios["fig5_depth_steps"]["proposed"]["vertex_runs"] = [
            {"vertex": f"vertex_{i}", "settling_time_s": 50.0 + i, "final_abs_error": 0.01} for i in range(1, 5)]
        scenarios["fig9_circle_3d"]["proposed"]["final_cross_track_error_m"] = 1.25 * scale
        scenarios["fig9_circle_3d"]["proposed_corrected"]["final_cross_track_error_m"] = 0.0375 * scale
        scenarios["fig9_circle_3d"]["anfsmc"]["final_cross_track_error_m"] = -0.7589 * scale
        for spec in FIGURES.values():
            for controller in spec.controllers:
                scenarios.setdefault(spec.scenario, {}).setdefault(controller, {"iae": 1.0})
        return scenarios

    fins = {"paper": {"max_angle_rad": 0.4, "max_rate_rad_s": None, "time_constant_s": None},
            "realistic": {"max_angle_rad": 0.4, "max_rate_rad_s": 0.2, "time_constant_s": 0.5}}
    conditions = {name: {"name": name, "description": f"fixture condition {name}", "fins": fins[name],
                         "fins_text": f"fins of {name}"} for name in CONDITIONS}
    scenarios = {"paper": condition_scenarios(1.0), "realistic": condition_scenarios(1.5)}
    tuning = {"_budget": {"evaluations_per_dimension": 1, "rule": "1 × (n + 1) fixture evaluations",
                          "seeds": [1, 2, 3], "optimizer": "fixture optimizer",
                          "training": "fixture training manoeuvres"}}
    controllers = {}
    for condition in CONDITIONS:
        tuning[condition] = {c: {"evaluations": 34, "evaluations_per_plane": {"vertical": 17, "horizontal": 17},
                                 "tuned_parameter_count": {"vertical": 16, "horizontal": 16},
                                 "objective": 3.25 + k, "objective_per_plane": {"vertical": 1.0, "horizontal": 2.25 + k},
                                 "start_objective_per_plane": {"vertical": 2.0, "horizontal": 4.5},
                                 "parameters": {"vertical": {"q_w": 1.5, "depth_gain_per_m": 0.2},
                                                "horizontal": {"heading_gain_per_s": 0.75 + k}}, "seed": 1}
                             for k, c in enumerate(CONTROLLERS)}
        controllers[condition] = {c: {"gains": None if c == "anfsmc" else
                                      {"vertical": [-0.5, -0.25, -0.125], "horizontal": [1.5, -1.0]},
                                      "outer_gains": {"depth_gain_per_m": 0.2, "heading_gain_per_s": 0.75},
                                      "corrected_laws": c == "proposed_corrected"} for c in CONTROLLERS}
    window = {"rows": [{"condition": "paper", "heading_gain_per_s": 2.0, "failed": False,
                        "final_cross_track_error_m": 0.0539, "max_cross_track_after_transient_m": 0.0553,
                        "max_abs_rudder_rad": 0.4},
                       {"condition": "realistic", "heading_gain_per_s": 2.0, "failed": True,
                        "error": "fixture divergence at t = 35 s"}], "note": "fixture window"}
    results = {
        "synthetic": True,
        "linearization": linearization,
        "synthesis": synthesis,
        "conditions": conditions,
        "tuning": tuning,
        "controllers": controllers,
        "scenarios": scenarios,
        "paper_gain_window": window,
        "scenario_settings": {"fig8_spline": {"x_coefficients": list(paper.TABLE4["p"]),
                                              "y_coefficients": list(paper.TABLE4["q"])},
                              "fig5_depth_steps": {"depth_steps": [list(s) for s in paper.DEPTH_STEPS],
                                                   "settling_band_m": 0.1},
                              "fig9_circle_3d": {"look_ahead_m": 10.0, "radius_m": 100.0, "speed_m_s": 2.0,
                                                 "heading_gain_per_s": 0.5}},
        "assumptions": [{"item": "fixture", "paper": "n/a", "ours": "made-up numbers", "reason": "a test"}],
        "robustness": synthetic_robustness(rng),
        "environment": {"packages": {"drake": "1.51.1", "numpy": np.__version__},
                        "machine": {"platform": "test", "cpus": 2}, "run_seconds": 12.5},
    }
    results["sensitivity"], results["claims"] = _sensitivity_and_claims(results)
    return results


def synthetic_robustness(rng) -> dict:
    """A robustness section with the structure study.montecarlo.robustness writes (made-up numbers)."""
    metrics = {"cross_track_rms_after_transient_m": "cross-track RMS after the transient [m]",
               "depth_iae": "depth IAE ∫|z - z_D| dt [m s]"}

    def stats(k, completed=50):
        return {"n": 50, "n_completed": completed,
                "cross_track_rms_after_transient_m": {"median": 1.25 + k, "p95": 2.5 + k} if completed else
                {"median": None, "p95": None},
                "depth_iae": {"median": 3.0, "p95": 4.0}, "success_fraction": 1.0 - 0.1 * k,
                "completed_fraction": completed / 50,
                "failure_drivers": [{"coefficient": "Mq", "correlation": 0.4}] if k else [],
                "samples": {"cross_track_rms_after_transient_m": rng.gamma(2.0, 1.0 + k, 50).tolist()}}

    cases = [{"mission": "fig9_circle_3d", "p_percent": p, "duration_s": 600.0,
              "controllers": {c: stats(k, 0 if c == "paper_gain" else 50) for k, c in enumerate(CONTROLLERS)}}
             for p in (10.0, 20.0)]
    cases[0]["controllers"]["anfsmc"]["cross_track_rms_after_transient_m"] = {"median": 0.3957, "p95": 0.3958}
    cases[0]["controllers"]["proposed"].update(success_fraction_ci95=[0.9287, 1.0])       # intervals, if present
    cases[0]["controllers"]["proposed"]["depth_iae"].update(median_ci95=[2.75, 3.25])
    plane = {"margin_percent": 99.96, "margin_capped_by_model": True, "percent": [0.0, 10.0, 99.0],
             "feasible": [True, True, True], "cost_bound": [4.5, 4.8, 8.2],
             "worst_vertex_max_real": [-0.45, -0.44, -0.3], "gain_10_worst_vertex_max_real": [-0.46, -0.44, -0.31],
             "paper_gain_worst_vertex_max_real": [-0.15, -0.15, -0.13], "gain_10": [-0.5, -0.37, -0.55],
             "mission": "fig5_depth_steps", "metric": "depth IAE ∫|z - z_D| dt [m s]", "duration_s": 600.0,
             "worst_vertex_iae": [139.2, 137.3, 124.6], "vertex_failures": [0, 0, 0],
             "gain_10_worst_vertex_iae": [137.3, 137.3, 137.4], "gain_10_vertex_failures": [0, 0, 0]}
    run = {"completed": True, "failure_time_s": None, "cross_track_rms_after_transient_m": 1.3, "depth_iae": 26.7,
           "control_energy": 1.4, "max_depth_error_after_transient_m": 0.05, "success": True, "integrator_steps": 1200}
    aborted = dict(run, completed=False, failure_time_s=70.0, success=False, cross_track_rms_after_transient_m=None,
                   depth_iae=None, control_energy=None, max_depth_error_after_transient_m=None)
    disturbances = {"mission": "fig9_circle_3d", "duration_s": 600.0, "simulator": "fixture simulator",
                    "success_bounds": "fixture bounds",
                    "cases": {"none": {"description": "no disturbance", "blocks": [],
                                       "controllers": {c: (aborted if c == "paper_gain" else
                                                           dict(run, cross_track_rms_after_transient_m=0.3957)
                                                           if c == "anfsmc" else run) for c in CONTROLLERS}},
                              "current_constant": {"description": "fixture current 0.28 m/s", "blocks": ["current"],
                                                   "controllers": {c: run for c in CONTROLLERS}}}}
    return {"monte_carlo": {"seed": 7, "n": 50, "coefficients": ["Zwdot", "Mq"], "distribution": "fixture uniform",
                            "integration": "fixture RK4", "statistics": "fixture median",
                            "success_bounds": {"all_missions": "fixture abort bounds",
                                               "fig9_circle_3d": "fixture circle bounds"},
                            "metrics": metrics, "cases": cases},
            "sweep": {"vertical": plane, "horizontal": dict(plane, mission="fig7_yaw_steps", gain_10=[1.1, -1.1],
                                                            metric="heading IAE ∫|ψ - ψ_D| dt [rad s]")},
            "disturbances": disturbances,
            "lqr_gains": {"vertical": [-0.47, -0.37, -0.54], "horizontal": [1.09, -1.0]},
            "figures": {"sweep": "robustness_sweep.png"},
            "figure_captions": {"sweep": "Fixture sweep caption on fig5_depth_steps."},
            "timings_s": {"sweep": 1.5, "total": 2.5}}


def _sensitivity_and_claims(results: dict) -> tuple[dict, list]:
    """The sensitivity section and the ledger, built by the study's own functions on a small grid:
    both base points and a saturation point whose metrics are the paper condition's, with ours doubled."""
    from study.reproduce import claims_section
    from study.paper.sensitivity import GridPoint, sensitivity_section

    points = [GridPoint("paper", "base", "", "ideal", 0.4, 1.0, 1),
              GridPoint("realistic", "base", "", "servo", 0.4, 1.0, 1),
              GridPoint("paper", "saturation", "0.3 rad", "ideal", 0.3, 1.0, 1)]
    changed = json.loads(json.dumps(results["scenarios"]["paper"]))
    for runs in changed.values():
        runs["proposed"] = {k: (2 * v if isinstance(v, float) else v) for k, v in runs["proposed"].items()}
    metrics = [results["scenarios"]["paper"], results["scenarios"]["realistic"], changed]
    sensitivity = _plain(sensitivity_section(points, metrics, results["scenario_settings"], SUBJECTS))
    return sensitivity, _plain(claims_section(None, dict(results, sensitivity=sensitivity)))


def _plain(section):
    """A section's JSON payload (the study's sections may return a result object with ``to_dict``)."""
    return section.to_dict() if hasattr(section, "to_dict") else section


def synthetic_series() -> dict:
    """Time series for every panel (made-up signals with the right names)."""
    t = np.linspace(0.0, 60.0, 121)
    series = {}
    for spec in FIGURES.values():
        runs = {}
        for k, controller in enumerate(spec.controllers):
            decay = np.exp(-t / (10.0 + 5 * k))
            run = {"t": t}
            for name in ("depth", "desired_depth", "depth_error", "pitch_rate", "pitch", "stern_angle", "heading",
                         "desired_heading", "heading_error", "yaw_rate", "rudder_angle", "along_track_error",
                         "cross_track_error"):
                run[name] = 0.1 * decay * np.sin(0.2 * t + k) + (4.0 if name.endswith("depth") else 0.0)
            angle = 0.02 * t
            run["x"] = 100 * np.sin(angle) + k
            run["y"] = 100 * (1 - np.cos(angle))
            run["path_x"], run["path_y"] = 100 * np.sin(angle), 100 * (1 - np.cos(angle))
            runs[controller] = run
        if spec.scenario == "fig9_circle_3d":
            c = np.linspace(0, 2 * np.pi, 100)
            runs["path"] = {"x": 100 * np.sin(c), "y": 100 * (1 - np.cos(c)), "z": np.full_like(c, 10.0)}
        series[spec.scenario] = runs
    return series


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    directory = tmp_path_factory.mktemp("inputs")
    results_path = directory / "results.json"
    results_path.write_text(json.dumps(synthetic_results(), allow_nan=False))
    save_timeseries(directory / "timeseries.npz", synthetic_series(), synthetic=True, sample_rate_hz=2.0)
    save_timeseries(directory / "timeseries_realistic.npz", synthetic_series(), synthetic=True, sample_rate_hz=2.0)
    from study.report.figures import ecdf_figure, figure_to_png
    (directory / "robustness_sweep.png").write_bytes(figure_to_png(ecdf_figure({"proposed": [1, 2, 3]}, "x")))
    return results_path


@pytest.fixture(scope="module")
def rendered(inputs, tmp_path_factory):
    """The page rendered once for the module, through the command line (``python -m study.report.render``),
    with the executed notebook saved beside it (``report.ipynb``)."""
    from study.report.render import main

    out = tmp_path_factory.mktemp("report")
    assert main(["--results", str(inputs), "--out", str(out), "--save-notebook", str(out / "report.ipynb")]) == 0
    return out / "index.html"


# ----------------------------------------------------------------------
def test_timeseries_round_trip(tmp_path):
    series = synthetic_series()
    path = save_timeseries(tmp_path / "ts.npz", series, synthetic=True)
    loaded = load_timeseries(path)
    assert loaded.synthetic and loaded.meta["schema"] == 1
    assert set(loaded.series) == set(series)
    run = loaded.series["fig5_depth_steps"]["proposed"]
    np.testing.assert_array_equal(run["t"], series["fig5_depth_steps"]["proposed"]["t"])   # float64 times
    np.testing.assert_allclose(run["depth"], series["fig5_depth_steps"]["proposed"]["depth"], rtol=1e-6)
    for figure in FIGURES:
        assert missing_signals(loaded.series, figure) == []


@pytest.mark.parametrize("mutate, message", [
    (lambda s: s["fig5_depth_steps"]["proposed"].pop("t"), "no time signal"),
    (lambda s: s["fig5_depth_steps"]["proposed"].__setitem__("depth", np.zeros(3)), "length"),
    (lambda s: s["fig5_depth_steps"]["proposed"]["depth"].__setitem__(0, np.nan), "NaN"),
    (lambda s: s["fig5_depth_steps"]["proposed"].__setitem__("t", np.zeros(121)), "increasing"),
])
def test_timeseries_validation(mutate, message):
    series = synthetic_series()
    mutate(series)
    with pytest.raises(ValueError, match=message):
        validate_timeseries(series)


def test_printed_tolerance():
    assert printed_tolerance(-5079.25) == pytest.approx(0.005)
    assert printed_tolerance(-0.018) == pytest.approx(0.0005)
    assert printed_tolerance(1.3e-5) == pytest.approx(0.05e-5)
    assert printed_tolerance(0.81) == pytest.approx(0.005)
    assert printed_tolerance(0.0) == pytest.approx(0.5)


def test_strict_mode_lists_what_is_missing(tmp_path):
    results = synthetic_results()
    del results["robustness"]
    results["scenarios"]["realistic"]["fig6_depth_sine"].pop("anfsmc")
    del results["claims"][0]["headline"]
    path = tmp_path / "results.json"
    path.write_text(json.dumps(results))
    with pytest.raises(ReportError) as error:
        ReportData.load(path)
    text = str(error.value)
    assert "robustness" in text and "scenarios.realistic.fig6_depth_sine has no 'anfsmc'" in text
    assert "timeseries.npz" in text and "timeseries_realistic.npz" in text
    assert f"claim {results['claims'][0]['id']!r} has no headline verdict" in text
    loose = ReportData.load(path, strict=False)
    assert loose.problems
    path.write_text(json.dumps(results).replace("12.5", "NaN", 1))
    with pytest.raises(ReportError, match="NaN"):
        ReportData.load(path, strict=False)


@pytest.mark.slow
def test_non_strict_render_shows_missing_parts(tmp_path):
    results = synthetic_results()
    del results["assumptions"]
    path = tmp_path / "results.json"
    path.write_text(json.dumps(results))
    page = render_report(path, tmp_path / "out", strict=False, replay=False).read_text()
    text = html.unescape(page)          # the page's own entities (&#x27; for ')
    assert "Incomplete report" in text and "no 'assumptions' section" in text
    assert 'id="fig5a"' in page          # everything that is there is still drawn


@pytest.mark.slow
def test_page_has_every_element(rendered):
    page = rendered.read_text()
    for element_id in FIGURE_IDS:
        assert re.search(rf'<figure[^>]*\bid="{element_id}"[^>]*>\s*<img', page), element_id
        assert re.search(rf'<figure[^>]*\bid="{element_id}".*?<figcaption>', page, re.S), element_id
    for element_id in TABLE_IDS:
        assert re.search(rf'<table[^>]*\bid="{element_id}"', page), element_id
    for element_id in FIGURE_IDS[1:]:      # every panel is drawn for the realistic condition too
        assert re.search(rf'<figure[^>]*\bid="{element_id}-realistic"[^>]*>\s*<img', page), element_id
    for element_id in ("findings", "conditions-table", "tuning-budget", "tuning-paper", "tuning-realistic",
                       "controllers-table", "paper-gain-window-table", "sensitivity-grid", "metrics-fig5",
                       "metrics-fig5-realistic", "metrics-fig9-realistic", "metrics-fig5-vertices", "fig9-realistic"):
        assert f'id="{element_id}"' in page, element_id
    for element_id in ("claims-table", "audit-table", "assumptions-table", "environment-table", "robustness-mc-0",
                       "robustness-mc-0-cross_track_rms_after_transient_m-ecdf",
                       "robustness-mc-0-cross_track_rms_after_transient_m-box",
                       "robustness-sweep", "robustness-disturbances", "robustness-figure-sweep"):
        assert f'id="{element_id}"' in page, element_id
    assert "SYNTHETIC TEST DATA" in page
    assert page.count('href="replay_fig9.html"') >= 3      # header, both navigations (Fig. 9 too): linked, written
    # The paper's numbers come from aurv_drake.model.paper: the printed gain is shown.
    assert "−0.3362" in page and "−8.9634" in page
    assert "reproduced" in page and "never" in page
    assert "study run time 12.5 s" in page
    assert "Mq (0.4)" in page and "undefined" not in page
    assert "(0.25, ∞)" in page


@pytest.mark.slow
def test_page_is_self_contained_and_clean(rendered):
    page = rendered.read_text()
    assert check_self_contained(page) == []
    assert not re.search(r'<(script|link|img|iframe)[^>]+(src|href)="(https?:)?//', page)
    assert "<script" not in page               # no scripts at all
    text = re.sub(r'data:[^"]+', "", page)
    assert "NaN" not in text and "nan" not in re.sub(r"<[^>]+>", " ", text).split()
    assert "TODO" not in text and "placeholder" not in text.lower()
    # Every embedded image decodes.
    for mime, payload in re.findall(r'src="data:(image/[a-z+]+);base64,([^"]+)"', page):
        data = base64.b64decode(payload)
        assert data[:8] == b"\x89PNG\r\n\x1a\n" if mime == "image/png" else b"<svg" in data[:2000]


def test_check_self_contained_catches_external_resources():
    assert check_self_contained('<script src="https://cdn.example/x.js"></script>')
    assert check_self_contained('<link rel="stylesheet" href="style.css">')
    assert check_self_contained('<img src="http://example.com/a.png">')
    assert check_self_contained("<style>body{background:url(a.png)}</style>")
    assert not check_self_contained('<img src="data:image/png;base64,AAAA"><a href="replay_fig9.html">r</a>')


@pytest.mark.slow
def test_replay_file(rendered):
    replay = rendered.with_name("replay_fig9.html")
    assert replay.exists()
    size = replay.stat().st_size
    assert 1e6 < size < 20e6                     # viewer inlined (~2.2 MB) plus a small recording
    page = replay.read_text()
    # three.js and the scene are inline: no script is loaded from anywhere.
    assert not re.search(r"<script[^>]+src=", page)
    payloads = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page)
    blob = b"".join(base64.b64decode(p) for p in payloads)
    assert b"set_animation" in blob and b"/vehicles/proposed" in blob and b"/vehicles/anfsmc" in blob
    assert "SYNTHETIC TEST DATA" in page


def test_write_replay_validates(tmp_path):
    from study.report.replay import write_replay
    t = np.linspace(0, 10, 11)
    good = np.zeros((11, 3))
    with pytest.raises(ValueError, match="shape"):
        write_replay(t, np.zeros((10, 3)), good, good, tmp_path / "r.html")
    with pytest.raises(ValueError, match="increasing"):
        write_replay(np.zeros(11), good, good, good, tmp_path / "r.html")
    out = write_replay(t, np.column_stack([t, 0 * t, 10 + 0 * t]), good, good, tmp_path / "r.html",
                       frames_per_second=2.0)
    assert out.exists() and out.stat().st_size > 1e6


def _chromium(url: str, tmp_path: Path, extra=()) -> subprocess.CompletedProcess:
    profile = tmp_path / "profile"
    command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
               "--disable-component-update", "--no-first-run", f"--user-data-dir={profile}",
               "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000", *extra, url]
    return subprocess.run(command, capture_output=True, text=True, timeout=120)


def _console_messages(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if ":CONSOLE" in line]


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install -y chromium)")
def test_chromium_renders_without_console_errors(rendered, tmp_path):
    """Load index.html offline in headless Chromium: the DOM has every element,
    the console stays silent and no network request is attempted."""
    result = _chromium(rendered.as_uri(), tmp_path, ["--dump-dom"])
    assert result.returncode == 0, result.stderr[-2000:]
    dom = result.stdout
    for element_id in FIGURE_IDS + list(TABLE_IDS):
        assert f'id="{element_id}"' in dom, element_id
    assert _console_messages(result.stderr) == []
    assert "net::ERR" not in result.stderr
    shot = tmp_path / "page.png"
    result = _chromium(rendered.as_uri(), tmp_path, ["--window-size=1280,2000", f"--screenshot={shot}"])
    assert shot.exists() and shot.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install -y chromium)")
def test_chromium_replay_has_no_script_errors(rendered, tmp_path):
    """The replay needs WebGL; headless Chromium provides it in software
    (SwiftShader).  Only the driver's performance notes may appear."""
    replay = rendered.with_name("replay_fig9.html")
    result = _chromium(replay.as_uri(), tmp_path, ["--enable-unsafe-swiftshader", "--dump-dom"])
    assert result.returncode == 0
    errors = [m for m in _console_messages(result.stderr)
              if "GL Driver Message" not in m and "GPU stall" not in m]
    assert errors == []
    assert 'id="meshcat-pane"' in result.stdout


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install -y chromium)")
def test_browser_figures_are_legible_and_discussed(rendered, inputs):
    """Issue 14, done-when: at 1,400 px every figure has a discussion paragraph with a number of
    results.json, no raster image has fewer than 2 pixels per displayed pixel, no SVG text is below
    9 px (figures in closed <details> are opened first)."""
    from study.report.browser import check, measure
    found = measure(rendered, 1400)
    ids = {f["id"] for f in found["figures"]}
    assert set(FIGURE_IDS) | {"fig9d", "fig9d-realistic", "robustness-figure-sweep"} <= ids
    assert all(f["visible"] for f in found["figures"])
    svg = [i for f in found["figures"] for i in f["images"] if i["kind"] == "svg"]
    assert len(svg) >= len(FIGURE_IDS) and all(i["text_nodes"] > 0 for i in svg)
    assert check(found, json.loads(inputs.read_text())) == []
    # The check does catch what it promises to.
    broken = json.loads(json.dumps(found))
    broken["figures"][0]["discussion"] = "a discussion with no number"
    broken["figures"][1]["images"][0].update(kind="png", natural_width=100, displayed_width=578.0)
    broken["figures"][2]["images"][0]["min_font_px"] = 7.5
    problems = check(broken, json.loads(inputs.read_text()))
    assert len(problems) == 3 and "no number" in problems[0] and "100 px image" in problems[1] and "7.50 px" in problems[2]


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install -y chromium)")
def test_browser_at_390_px_svg_text_is_legible_and_the_page_does_not_scroll_sideways(rendered, inputs):
    """At a phone's 390 px (an iframe: headless Chromium's window is wider) an SVG figure keeps the width
    it is drawn for and scrolls inside its <figure>: its text stays >= 9 px (shrunk, it was 4.5-6.5 px),
    the page itself does not scroll sideways, and the checks of 1,400 px hold."""
    from study.report.browser import check, measure
    found = measure(rendered, 390)
    assert found["width"] == 390 and found["scroll_width"] <= 390
    svg = [i for f in found["figures"] for i in f["images"] if i["kind"] == "svg"]
    assert len(svg) >= len(FIGURE_IDS) and min(i["min_font_px"] for i in svg) >= 9.0
    assert all(f["left"] >= 0 and f["left"] + f["width"] <= 390.5 for f in found["figures"] if f["visible"])
    assert check(found, json.loads(inputs.read_text())) == []


def test_the_page_links_the_replay_the_render_writes_not_a_file_found_on_the_way(inputs, tmp_path):
    """The render writes replay_fig9.html beside the notebook's run: the page links it because it is
    written (``replay=True``), not because the file happens to be there already (it was a race)."""
    from study.report.base import ReportData
    out = tmp_path / "out"
    out.mkdir()
    assert ReportData.load(inputs, out_dir=out, strict=False).links_replay() is False
    assert ReportData.load(inputs, out_dir=out, strict=False, replay=True).links_replay() is True
    (out / "replay_fig9.html").write_text("<html></html>")
    assert ReportData.load(inputs, out_dir=out, strict=False).links_replay() is True


def test_numbers_of_a_discussion_are_matched_to_results_at_their_precision():
    from study.report.browser import check, numbers_in
    assert numbers_in("0.3957 m, 1.358×10−6 m and −0.4978") == [(0.3957, 5e-05), (1.358e-06, 5e-10), (-0.4978, 5e-05)]
    found = {"figures": [{"id": "x", "discussion": "ends 0.3957 m off, Fig. 9 at 10 %", "images": []},
                         {"id": "y", "discussion": "ends 0.3958 m off, Fig. 9 at 10 %", "images": []}]}
    problems = check(found, {"a": [0.39572123, True], "b": {"c": 10}})
    assert problems == ["y: no number of results.json in its discussion"]


def test_timeseries_from_runs_skips_failed_runs():
    from types import SimpleNamespace

    from study.report.figures import timeseries_from_runs
    t = np.linspace(0, 10, 21)
    good = SimpleNamespace(time=t, series={"depth": np.sin(t), "desired_heading": np.mod(0.5 * t, 2 * np.pi) - np.pi})
    runs = {"fig6_depth_sine": {"proposed": good, "anfsmc": RuntimeError("diverged")}}
    series = timeseries_from_runs(runs, rate_hz=1.0, paths={"fig6_depth_sine": {"x": [0, 1], "y": [0, 1]}})
    assert set(series["fig6_depth_sine"]) == {"proposed", "path"}
    entry = series["fig6_depth_sine"]["proposed"]
    np.testing.assert_allclose(entry["t"], np.arange(0, 11.0))
    assert np.all(np.diff(entry["desired_heading"]) > 0)      # unwrapped before interpolation
    native = timeseries_from_runs(runs)
    np.testing.assert_array_equal(native["fig6_depth_sine"]["proposed"]["t"], t)


def test_failed_run_is_reported_not_drawn(tmp_path):
    results = synthetic_results()
    results["scenarios"]["realistic"]["fig8_spline"]["anfsmc"] = {"failed": True, "error": "diverged at t = 12 s"}
    results["sensitivity"], results["claims"] = _sensitivity_and_claims(results)
    series = synthetic_series()
    path = tmp_path / "results.json"
    path.write_text(json.dumps(results))
    save_timeseries(tmp_path / "timeseries.npz", series, synthetic=True)
    del series["fig8_spline"]["anfsmc"]
    save_timeseries(tmp_path / "timeseries_realistic.npz", series, synthetic=True)
    report = ReportData.load(path)               # strict: a recorded failure is not a gap
    from study.report.render import scenario_figure_html
    section = scenario_figure_html(report, "fig8")
    assert "the run failed" in section and "realistic condition: diverged at t = 12 s" in section
    assert 'id="fig8a"' in section and 'id="fig8a-realistic"' in section
    assert section.count("the run failed") == 1             # the paper condition's ANFSMC run is drawn


@pytest.mark.slow
def test_command_line_and_saved_notebook(rendered, tmp_path):
    from study.report.render import main
    assert rendered.exists() and (rendered.parent / "replay_fig9.html").exists()
    executed = json.loads((rendered.parent / "report.ipynb").read_text())
    assert any(cell.get("outputs") for cell in executed["cells"] if cell["cell_type"] == "code")
    assert list(rendered.parent.glob("**/kernel-ipc*")) == [] and not list(Path.cwd().glob("kernel-ipc*"))
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert main(["--results", str(bad), "--out", str(tmp_path / "bad")]) == 2


def test_notebook_is_a_jupytext_percent_notebook():
    import jupytext

    from study.report.render import NOTEBOOK
    notebook = jupytext.read(NOTEBOOK)
    tags = [cell.metadata.get("tags", []) for cell in notebook.cells]
    assert ["parameters"] in tags
    code = "\n".join(cell.source for cell in notebook.cells if cell.cell_type == "code")
    # The notebook types no result: every number on the page comes from the data.
    assert not re.search(r"(?<![\w.])\d+\.\d+", code)


def test_synthetic_data_never_reaches_the_published_report(inputs, monkeypatch):
    import study.report.render as render_module
    published = Path(render_module.__file__).resolve().parents[2] / "report"
    with pytest.raises(ReportError, match="synthetic"):
        render_report(inputs, published, replay=False)


def test_robustness_figures_accept_a_mapping_or_a_list():
    from study.report.robustness import figure_items
    assert figure_items({"sweep": "a.png"}) == [{"id": "robustness-figure-sweep", "file": "a.png",
                                                  "caption": "Sweep."}]
    items = [{"id": "x", "file": "b.svg", "caption": "c"}]
    assert figure_items(items) == items
    assert figure_items(None) == []


def test_auto_tables_pivot_cases_and_sweeps():
    from study.report.robustness import auto_tables
    sweep = {"vertical": {"percent": [0, 10, 20], "feasible": [True, True, False], "gain_10": [1.0, 2.0],
                          "mission": "fig5"}}
    page = auto_tables(sweep, "s", "sweep")
    assert page.count("<table") == 2 and "<th>percent</th>" in page and "<th>feasible</th>" in page
    cases = {"mission": "fig9", "cases": {"none": {"description": "nominal", "controllers": {
        "proposed": {"completed": True, "cross_track_rms_m": 1.2}, "anfsmc": {"completed": False}}}}}
    page = auto_tables(cases, "d", "disturbances")
    assert 'id="d"' in page and "<th>cross track rms m</th>" in page and "absent" in page
    assert "nominal" in page


# ----------------------------------------------------------------------
# Value checks of the sections built for the two conditions, tuning and the ledger
def _element(page: str, element_id: str, tag: str) -> str:
    """The HTML of the element with ``id`` (up to its closing tag; no nesting of the same tag)."""
    start = page.index(f'id="{element_id}"')
    start = page.rindex(f"<{tag}", 0, start)
    return page[start:page.index(f"</{tag}>", start)]


def _text(fragment: str) -> str:
    import html
    return " ".join(html.unescape(re.sub(r"<[^>]+>", " ", fragment)).split())


def _report(inputs):
    return ReportData.load(inputs)


def test_findings_read_their_numbers_from_results(inputs):
    from study.report.findings import findings
    from study.report.render import findings_html
    results = json.loads(inputs.read_text())
    text = " ".join(p["text"] for p in findings(results))
    # The Fig. 9 circle: the paper's laws vs the corrected laws, under both conditions (fixture values).
    for value in ("1.25 m", "0.0375 m", "1.88 m"):       # realistic = 1.5 x paper
        assert value in text, value
    assert re.search(r"0\.056[23] m corrected", text)
    assert "1 × (n + 1) fixture evaluations" in text and "fixture optimizer" in text
    assert f"Of the {len(results['claims'])} claims tested" in text
    # Change the run: the summary follows (nothing is typed in).
    results["scenarios"]["paper"]["fig9_circle_3d"]["proposed"]["final_cross_track_error_m"] = 7.77
    results["tuning"]["_budget"]["rule"] = "23 × (n + 1) changed evaluations"
    changed = " ".join(p["text"] for p in findings(results))
    assert "7.77 m" in changed and "1.25 m" not in changed and "23 × (n + 1) changed evaluations" in changed
    section = findings_html(_report(inputs))
    assert section.startswith('<section id="findings">') and "0.0375 m" in section


def test_findings_name_the_printed_gain_window_and_the_audit(inputs):
    from study.report.findings import findings
    results = json.loads(inputs.read_text())
    by_topic = {p["topic"]: p["text"] for p in findings(results)}
    window = by_topic["printed gain on the circle"]
    assert "only for K_ψ = 2 1/s" in window and "0.0539 m" in window
    assert "Under the realistic condition it diverges on the circle for every K_ψ tried (2 1/s)" in window
    assert "servo, not the rudder's travel" in window
    audit = by_topic["audit of the printed gains"]
    assert "±42 %" in audit and "±12.5 %" in audit and "not a certificate" in audit


def _visible_findings(section: str) -> str:
    """The text of the findings section a reader sees without opening its "All findings" disclosure."""
    return _text(re.sub(r"<details\b.*?</details>", " ", section, flags=re.S))


def _committed_report(tmp_path) -> ReportData:
    """The committed results (part of the repository) as the report loads them, without the time series."""
    path = Path(__file__).resolve().parent.parent / "report" / "results.json"
    return ReportData(results=json.loads(path.read_text()), results_path=path, series={}, timeseries_meta={},
                      out_dir=tmp_path)


def test_findings_for_a_busy_reader(inputs, tmp_path):
    """Issue 26 item 1: a bottom line of at most three sentences and key findings, together at most 400
    words in one number format (no 1e-06 style), every other finding behind the "All findings" disclosure."""
    from study.report.findings import bottom_line
    from study.report.render import findings_html
    for report in (_report(inputs), _committed_report(tmp_path)):
        section = findings_html(report)
        visible = _visible_findings(section)
        assert len(visible.split()) <= 400, len(visible.split())
        assert not re.search(r"\d[eE][+-]?\d", _text(section)), re.findall(r"\S*\d[eE][+-]?\d\S*", _text(section))
        assert 'id="bottom-line"' in section and 'id="key-findings"' in section
        assert re.search(r'<details id="all-findings"><summary>All findings</summary>', section)
        everything = _text(section[section.index('<details id="all-findings">'):])
        assert "Of the " in everything and "claims tested" in everything         # the full paragraphs, kept
        bottom = bottom_line(report.results)
        assert 0 < len(re.findall(r"(?<!Fig)\.(?:\s|$)", bottom)) <= 3, bottom
        assert bottom in visible


def test_findings_key_paragraphs_read_their_numbers_from_results(inputs):
    from study.report.findings import key_findings
    results = json.loads(inputs.read_text())
    by_topic = {p["topic"]: p["text"] for p in key_findings(results)}
    assert set(by_topic) >= {"verdicts", "what decides the verdicts", "audit of the printed gains", "corrected laws",
                             "robustness"}
    points = len(results["sensitivity"]["grid"])
    verdicts = by_topic["verdicts"]
    assert f"The {len(results['claims'])} claims" in verdicts and f"{points}-point grid" in verdicts
    flipped = sum(bool(c["sensitivity"]["proposed"]["flipping_choices"]) for c in results["claims"])
    assert f"no choice flips {len(results['claims']) - flipped}." in by_topic["what decides the verdicts"]
    assert "1.25 m → 0.0375 m" in by_topic["corrected laws"]
    assert "K_ψ > 0.25 1/s" not in by_topic["audit of the printed gains"]       # the fixture's K is stable
    assert "Over 50 draws" in by_topic["robustness"] and "±42 %" in by_topic["robustness"]
    # Change the run: the key findings follow (nothing is typed in).
    results["scenarios"]["paper"]["fig9_circle_3d"]["proposed_corrected"]["final_cross_track_error_m"] = 2.5e-7
    results["synthesis"]["horizontal"]["paper"]["closed_loop_max_real"]["nominal"] = 0.15
    results["robustness"]["monte_carlo"]["n"] = 1000
    results["synthesis"]["vertical"]["max_uncertainty_percent"] = 37.5
    results["tuning"]["paper"]["paper_gain"]["objective_per_plane"]["horizontal"] = 3100.0
    changed = {p["topic"]: p["text"] for p in key_findings(results)}
    assert "1.25 m → 250 nm" in changed["corrected laws"]
    assert "unstable (largest real part 0.15 1/s) unless the yaw cascade has K_ψ > 0.25 1/s" in changed[
        "audit of the printed gains"]
    assert "Over 1000 draws" in changed["robustness"] and "±37.5 % (vertical)" in changed["robustness"]
    assert "the printed gain's horizontal loop" in changed["tuning caveat"] and "paper)" in changed["tuning caveat"]


def test_findings_number_format():
    from study.report.findings import fmt
    cases = {(0.00244, "m"): "2.44 mm", (0.884, "m"): "0.884 m", (1.51e-7, "m"): "151 nm", (3100.0, ""): "3100",
             (1.23e-5, "rad/s"): "12.3 µrad/s", (2.93e-5, ""): "29.3 × 10⁻⁶", (-0.155, "1/s"): "−0.155 1/s",
             (1.2e-3, "1/s"): "1.2 × 10⁻³ 1/s", (99.5, "%"): "99.5 %", (0.0099999, "m"): "0.01 m",
             (2.5e4, "m"): "25 km", (0.0, "m"): "0 m", (None, "m"): "—"}
    for (value, unit), text in cases.items():
        assert fmt(value, unit) == text, (value, unit)
    assert fmt(1.78e-15, "m", round_off=True) == "0 m (round-off)" and fmt(1.78e-15, "m") == "1.78 fm"
    assert fmt(66.041, digits=4) == "66.04"


def test_ledger_shows_every_headline_fraction_and_base_verdict(inputs):
    from study.report.render import claims_html
    results = json.loads(inputs.read_text())
    page = claims_html(_report(inputs))
    rows = page.split("<tr>")[2:]     # after the caption and the header row
    starts = {claim["id"]: next(i for i, row in enumerate(rows) if f'id="claim-{claim["id"]}"' in row)
              for claim in results["claims"]}
    assert len(set(starts.values())) == len(results["claims"])
    order = sorted(starts.values())
    for claim in results["claims"]:
        i = starts[claim["id"]]
        following = [k for k in order if k > i]
        row = _text("<tr>".join(rows[i:following[0] if following else len(rows)]))
        assert claim["headline"] in row, claim["id"]
        points = claim["sensitivity"]["proposed"]["points"]
        k = round(claim["fraction_reproduced"] * points)
        assert f"{k} of {points} grid points reproduced" in row, claim["id"]
        for check in claim["checks"]:
            assert check["check"] in row              # the tie tolerances are in the check text
        for condition in CONDITIONS:
            for subject, verdict in claim["conditions"][condition]["verdicts"].items():
                assert verdict in row
    # The saturation point flips some claim of the fixture (ours doubled there): the ledger names it.
    flipped = [c for c in results["claims"] if c["flipping_choices"]]
    assert any("saturation" in c["flipping_choices"] for c in flipped)
    for claim in flipped:
        assert f"flipped by: {', '.join(claim['flipping_choices'])}" in _text(page)
    assert "paper: saturation = 0.3 rad" in page


def test_ledger_is_one_row_per_claim_with_the_checks_behind_a_disclosure(inputs):
    """The ledger reads as a table (issue 26 item 2): one ``<tr>`` per claim with the claim, the paper's
    words (short), what was measured, the verdict word of each condition (a CSS class per verdict) and
    the headline over the grid with k of N; the checks and their values behind the row's ``<details>``;
    no visible cell over 60 words; a fixed layout inside a wrapper that scrolls on its own."""
    from bs4 import BeautifulSoup
    from study.report.format import num
    from study.report.render import _CSS, claims_html
    results = json.loads(inputs.read_text())
    soup = BeautifulSoup(claims_html(_report(inputs)), features="html.parser")
    wrapper = soup.find("div", class_="ledger-wrap")
    table = wrapper.find("table", id="claims-table", recursive=False)
    assert "ledger" in table["class"]
    header = [th.get_text(" ", strip=True) for th in table.thead.find_all("th")]
    assert header[:3] == ["claim", "the paper's words", "what we measured"]
    assert header[3:3 + len(CONDITIONS)] == [f"verdict, {c}" for c in CONDITIONS]
    rows = table.tbody.find_all("tr", recursive=False)
    assert len(rows) == len(results["claims"])
    points = len(results["sensitivity"]["grid"])
    css = {"reproduced": "v-reproduced", "not distinguished": "v-not-distinguished", "mixed": "v-mixed",
           "not reproduced": "v-not-reproduced", "not testable as set up": "v-not-testable-as-set-up"}
    for row, claim in zip(rows, results["claims"]):
        cells = row.find_all("td", recursive=False)
        assert len(cells) == 3 + len(CONDITIONS) + 1, claim["id"]
        assert cells[0].find(id=f"claim-{claim['id']}") is not None          # the anchor others link to
        assert claim["figure"] in cells[0].get_text(" ", strip=True)
        for cell, condition in zip(cells[3:], CONDITIONS):
            verdict = claim["conditions"][condition]["verdict"]
            word = cell.find("span", class_="verdict")
            assert word.get_text(strip=True) == verdict, (claim["id"], condition)
            assert css[verdict] in word["class"], (claim["id"], condition)
        grid = cells[-1].get_text(" ", strip=True)
        assert claim["headline_class"] in grid and f"{claim['reproduced_points']} of {points}" in grid, claim["id"]
        details = row.find_all("details")
        assert len(details) == 1 and details[0].summary is not None, claim["id"]
        hidden, hidden_html = details[0].get_text(" ", strip=True), details[0].decode_contents()
        for condition in CONDITIONS:
            for check in claim["conditions"][condition]["checks"]:
                assert check["check"] in hidden, (claim["id"], check["check"])
                for value in check["values"].values():
                    assert (value if isinstance(value, str) else num(value)) in hidden_html, (claim["id"], value)
        assert claim["headline"] in hidden and claim["statement"] in hidden
        quote = " ".join(claim["paper"].split())
        shown = cells[1].find("q")
        assert quote in (shown.get("title") or shown.get_text()) or quote in hidden, claim["id"]
        # What a reader sees without opening anything: the row minus the disclosure's body.
        for details_element in details:
            for child in list(details_element.children):
                if getattr(child, "name", None) != "summary":
                    child.extract()
        visible = [len(cell.get_text(" ", strip=True).split()) for cell in cells]
        assert max(visible) <= 60, (claim["id"], visible)
        assert len(cells[1].get_text(" ", strip=True).strip("…").split()) <= 28, claim["id"]
        for check in claim["checks"]:
            assert check["check"] not in row.get_text(" ", strip=True), claim["id"]   # moved behind the disclosure
    assert "table-layout:fixed" in _CSS and "div.ledger-wrap{max-width:100%;overflow-x:auto" in _CSS


def test_ledger_short_quote_and_metric():
    from study.report.sections import _claim_name, _short_metric, _short_quote
    short = "Figure 6b indicates the amount of energy utilized in tracking the sine wave."
    claim = ("It depicts that the energy consumption is more in the case of the proposed optimal state feedback "
             "controller.")
    assert _short_quote(short) == short
    assert _short_quote(f"{short} {claim}") == f"… {claim}"
    long = " ".join(f"w{i}" for i in range(40)) + "."
    assert _short_quote(long) == " ".join(f"w{i}" for i in range(25)) + " …"
    checks = [{"check": "Fig. 5: settling time [s] of proposed (our gain) ≤ the shortest step duration = 200"},
              {"check": "Fig. 5: final |error| [m] of proposed (our gain) ≤ the settling band = 0.1"}]
    assert html.unescape(_short_metric(checks)) == "settling time [s] ≤ 200; final |error| [m] ≤ 0.1"
    checks = [{"check": f"Fig. {n}: control energy ∫δ² dt [rad²·s], proposed (our gain) < ANFSMC "
                        "(tie if |Δ| ≤ max(1.000e-04 rad²·s, 1%))"} for n in (6, 8, 9)]
    assert html.unescape(_short_metric(checks)) == "control energy ∫δ² dt [rad²·s] in Figs. 6, 8, 9: proposed < ANFSMC"
    assert html.unescape(_short_metric([{"check": "something else (tie if |Δ| ≤ 1)"}])) == "something else"
    assert _claim_name({"id": "fig5d_error_to_zero", "figure": "5d"}) == ("Fig. 5d", "error to zero")
    assert _claim_name({"id": "conclusion_effort", "figure": "6, 8, 9"}) == ("Figs. 6, 8, 9", "conclusion: effort")


def test_both_conditions_tables_show_their_values(inputs):
    from study.report.render import conditions_html, controllers_html, scenario_figure_html, tuning_html
    report = _report(inputs)
    conditions = _text(_element(conditions_html(report), "conditions-table", "table"))
    assert "realistic fixture condition realistic fins of realistic 0.4 rad (22.9°) 0.5 s 0.2 rad/s (11.5°/s)" in conditions
    assert "no servo (ideal: fin = saturated command)" in conditions
    tuning = tuning_html(report)
    for condition in CONDITIONS:
        table = _text(_element(tuning, f"tuning-{condition}", "table"))
        assert "every controller and plane used 1 × (n + 1) evaluations for its n tuned parameters" in table
        assert "2 → 1" in table and "4.5 → 2.25" in table and "3.25" in table and "K ψ [1/s] = 3.75" in table
    assert "fixture training manoeuvres" in _text(_element(tuning, "tuning-budget", "table"))
    controllers = controllers_html(report)
    assert "[−0.5, −0.25, −0.125]" in controllers and "its own law" in controllers
    assert "tuned" in controllers and "max |K" in controllers       # differs from the synthesis table's K
    figure = scenario_figure_html(report, "fig9")
    paper = _text(_element(figure, "metrics-fig9", "table"))
    realistic = _text(_element(figure, "metrics-fig9-realistic", "table"))
    assert "1.25" in paper and "1.875" in realistic and "1.875" not in paper
    vertices = _text(_element(scenario_figure_html(report, "fig5"), "metrics-fig5-vertices", "table"))
    assert "vertex 4 54" in vertices


def test_sensitivity_grid_and_window_tables(inputs):
    from study.report.render import paper_gain_window_html, sensitivity_html
    report = _report(inputs)
    grid = _text(_element(sensitivity_html(report), "sensitivity-grid", "table"))
    assert "paper: saturation = 0.3 rad" in grid and "realistic: base" in grid
    assert len(re.findall(r" of 20\b| of \d+", grid)) >= 9        # claims reproduced per point and subject
    window = _text(_element(paper_gain_window_html(report), "paper-gain-window-table", "table"))
    assert "0.0539" in window and "failed: fixture divergence at t = 35 s" in window


def test_one_colour_per_controller():
    from study.report.figures import CONTROLLER_STYLES
    from study.report.base import CONTROLLER_TEXT
    colours = [CONTROLLER_STYLES[c]["color"] for c in CONTROLLERS]
    assert len(set(colours)) == len(CONTROLLERS)
    assert all(spec.controllers == CONTROLLERS for spec in FIGURES.values())   # every figure draws all four
    assert all(CONTROLLER_TEXT[c] == CONTROLLER_STYLES[c]["label"] for c in CONTROLLERS)


def test_report_wording():
    """Issue 10 item 6: the printed gain's failure is the servo's, and a vertex-eigenvalue test is no
    certificate."""
    from study.report.render import NOTEBOOK
    for path in (NOTEBOOK, Path(NOTEBOOK).with_name("render.py"), Path(NOTEBOOK).with_name("findings.py")):
        text = path.read_text().lower()
        assert "huge rudder" not in text, path
        assert "printed vertices" not in text, path
        for match in re.finditer(r"certif", text):
            window = text[max(0, match.start() - 200):match.end() + 100]
            assert not re.search(r"vertex[- ]eigenvalue[^.]*certified by", window), path


# ----------------------------------------------------------------------
# Issue 14: tables in natural scale, robustness as prose, discussions, labels
def test_gains_in_natural_scale_and_the_sign_of_the_horizontal_k(inputs):
    from study.report.render import linearization_html, synthesis_html
    report = _report(inputs)
    synthesis = synthesis_html(report)
    assert "Δ" not in _text(synthesis) and "beyond" not in synthesis        # different programs: no Δ
    assert "printed as 1 × 10" in synthesis and "<details open" in synthesis
    note = _text(synthesis[synthesis.index("Sign of the horizontal K"):])
    ours = np.ravel(report.get("synthesis", "horizontal", "drake", "K"))
    if np.sign(ours[0]) == np.sign(paper.HORIZONTAL["K"][0]):
        assert "printed sign pattern" in note
    else:
        assert "the v entry differs in sign" in note
    linearization = linearization_html(report)
    g = linearization[linearization.index("G<sub>T</sub> (nominal)"):]
    g = g[:g.index("</table>")]
    assert g.count("<tr>") == len(paper.VERTICAL["G"])                       # G_T as a column


def test_robustness_reads_as_prose(inputs):
    from study.report.render import robustness_html
    page = robustness_html(_report(inputs))
    text = _text(page)
    for element_id in ("robustness-method", "robustness-results", "anfsmc-offset", "sweep-iae", "robustness-claim"):
        assert f'id="{element_id}"' in page, element_id
    assert "50 draws (seed 7) of the 2 hydrodynamic coefficients" in text
    # The Method says what was drawn in plain words; the integration's implementation is in the environment.
    assert "fixture RK4" not in text and "implementation in the environment" in text
    from study.report.render import environment_html
    assert "fixture RK4" in _text(environment_html(_report(inputs)))
    assert "Fig. R1." in text and "Lqr gains" not in text and "Timings s" not in text
    # The ANFSMC offset: chi tan(U/(R K_psi)) from scenario_settings, the measured medians from the Monte Carlo.
    assert f"the prediction is {10.0 * np.tan(2.0 / 100.0 / 0.5):.4f} m" in text and "median 0.3957 m" in text
    # The sweep: re-designed IAE falls 139.2 -> 124.6, the fixed gain's is flat 137.3 -> 137.4.
    assert "(139.2 → 124.6)" in text and "(137.3 → 137.4)" in text
    assert "3D circle (Fig. 9)" in text and "fig9_circle_3d" not in text
    assert "100 % (92.9–100 %)" in text and "3 [2.75, 3.25] / 4" in text          # 95 % intervals where given


def test_panel_discussion_quotes_the_run(inputs):
    from study.report.discussion import anfsmc_circle_offset, panel_discussion
    report = _report(inputs)
    runs = report.get("scenarios", "paper", "fig9_circle_3d")
    text = _text(panel_discussion(report, "fig9", "a", "paper"))
    assert f"{runs['proposed']['final_cross_track_error_m']:g} m" in text
    offset = anfsmc_circle_offset(report.results, "paper")
    assert offset["heading_gain"] == report.get("controllers", "paper", "anfsmc", "outer_gains", "heading_gain_per_s")
    assert "Paper: <q>" in panel_discussion(report, "fig5", "d", "paper")
    angle = _text(panel_discussion(report, "fig7", "b", "paper"))
    assert "rad (" in angle and "°)" in angle                              # radians as stored, with degrees


@pytest.mark.slow
def test_page_has_no_placeholders_or_raw_keys(rendered):
    import html as html_module
    page = rendered.read_text()
    text = re.sub(r'src="data:[^"]+"', "", re.sub(r"<style>.*?</style>", "", page, flags=re.S))
    words = html_module.unescape(re.sub(r"<[^>]+>", " ", text)).split()
    assert "undefined" not in words and "absent" not in words and "None" not in words
    assert "none %" not in " ".join(words) and "none / none" not in " ".join(words)
    for key in ("cross_track_rms_after_transient_m", "settling_time_s", "current_constant", "heading_gain_per_s",
                "success_fraction", "gain_10_worst_vertex_iae"):
        assert key not in " ".join(words), key
    assert re.search(r'<nav [^>]*class="toc"', page) and "position:fixed" in page      # contents stay in view
    assert re.search(r'<a class="figlink" href="#fig5a">', page)                 # figure numbers link to themselves


def test_panels_drawn_ahead_are_the_panels_the_report_draws(inputs, tmp_path):
    """study.report.figures.draw_panels on two processes gives, for every panel of Figs. 5-9 and both
    conditions, the SVG the report draws itself; a page rendered with them is the same page; the file
    is ignored once a time series file changes (its digest)."""
    import re

    from study.report.figures import FIGURES, draw_panels
    from study.report.render import ReportData, render_report

    panels = draw_panels(inputs.with_name("timeseries.npz"), tmp_path / "panels.json")
    ahead = ReportData.load(inputs, strict=False, panels=panels)
    here = ReportData.load(inputs, strict=False)
    assert here.panel_svgs == {}
    expected = {(figure, panel.letter, condition, "" if condition == "paper" else condition)
                for condition in ("paper", "realistic") for figure, spec in FIGURES.items() for panel in spec.panels}
    assert set(ahead.panel_svgs) == expected
    for figure, letter, condition, note in sorted(expected)[::7]:
        assert ahead.panel_svgs[(figure, letter, condition, note)] == here.panel_svg(figure, letter, condition, note)
    pages = {}
    for name, given in (("ahead", panels), ("here", None)):
        out = tmp_path / name
        pages[name] = render_report(inputs, out, strict=False, replay=False, panels=given).read_text()
    images = {name: re.findall(r"data:image/[^\"']+", page) for name, page in pages.items()}
    assert len(images["here"]) > 20 and images["ahead"] == images["here"]
    # Everything before the environment table (which gives the render time) is the same.
    assert pages["ahead"].split('id="environment-table"')[0] == pages["here"].split('id="environment-table"')[0]
    # Another time series: the panels drawn ahead are not used.
    copy = tmp_path / "other"
    copy.mkdir()
    for path in inputs.parent.iterdir():
        (copy / path.name).write_bytes(path.read_bytes())
    with open(copy / "timeseries_realistic.npz", "ab") as handle:
        handle.write(b"\0")
    assert ReportData.load(copy / "results.json", strict=False, panels=panels).panel_svgs == {}


def test_a_kernel_started_ahead_renders_the_same_page_and_is_closed(inputs, tmp_path):
    """study.report.kernel.ReportKernel(warm=True), as the study starts it while its last section runs:
    the page is the one a fresh kernel renders (apart from the render time), the executed notebook's
    execution counts still start at 1, and the kernel, its sockets and its log are gone afterwards,
    also when the render fails before the notebook runs."""
    import nbformat

    from study.report.render import ReportError, render_report
    from study.report.kernel import ReportKernel

    kernel = ReportKernel(warm=True)
    directory = kernel.log_path.parent
    assert kernel.manager.is_alive()
    # The warm-up ran in the kernel: the report's modules are loaded there before any notebook cell.
    probe = kernel.ready().manager.client()
    probe.start_channels()
    try:
        probe.wait_for_ready(timeout=60)
        reply = probe.execute_interactive("", silent=True, store_history=False, timeout=60,
                                          user_expressions={"loaded": "'study.report.render' in sys.modules"})
    finally:
        probe.stop_channels()
    assert reply["content"]["user_expressions"]["loaded"]["data"]["text/plain"] == "True"
    pages = {}

    def study_handler(signum, frame):       # the caller's SIGTERM handler, kept while nbclient runs
        raise KeyboardInterrupt(signum)

    previous = signal.signal(signal.SIGTERM, study_handler)
    try:
        for name, given in (("ahead", kernel), ("fresh", None)):
            out = tmp_path / name
            pages[name] = render_report(inputs, out, strict=False, replay=False, kernel=given,
                                        notebook_path=out / "report.ipynb").read_text()
            assert signal.getsignal(signal.SIGTERM) is study_handler
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert pages["ahead"].split('id="environment-table"')[0] == pages["fresh"].split('id="environment-table"')[0]
    counts = [cell.get("execution_count") for cell in nbformat.read(tmp_path / "ahead" / "report.ipynb", 4).cells
              if cell.cell_type == "code"]
    assert counts[0] == 1 and counts == list(range(1, len(counts) + 1))
    assert not kernel.manager.has_kernel and not directory.exists()
    kernel.close()      # idempotent

    failing = ReportKernel()
    with pytest.raises(ReportError):
        render_report(tmp_path / "missing.json", tmp_path / "none", kernel=failing)
    assert not failing.manager.has_kernel and not failing.log_path.parent.exists()


def test_the_export_is_the_exporters_own_page(rendered):
    """study.report.render._export (each HTML output put back after nbconvert's pass) gives the document
    nbconvert's HTMLExporter writes itself: BeautifulSoup reads it as exactly that page."""
    import nbformat
    from bs4 import BeautifulSoup
    from nbconvert import HTMLExporter

    from study.report.render import _export

    notebook = nbformat.read(rendered.with_name("report.ipynb"), 4)
    exporter = HTMLExporter(template_name="basic")
    exporter.exclude_input = exporter.exclude_input_prompt = exporter.exclude_output_prompt = True
    reference, _ = exporter.from_notebook_node(notebook)
    ours = _export(notebook)
    assert str(BeautifulSoup(ours, features="html.parser")) == reference
    assert ours.count('class="output_html rendered_html output_subarea"') > 20
    assert "data-aurv-output" not in ours
    # The notebook is left as it was.
    assert nbformat.writes(notebook) == nbformat.writes(nbformat.read(rendered.with_name("report.ipynb"), 4))
