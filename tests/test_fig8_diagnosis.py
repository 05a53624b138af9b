"""The Fig. 8 diagnosis of the proposed gain (study.paper.fig8_diagnosis, study.report.fig8).

The diagnosis is computed once for the module from the frozen tuning at hand (about 5 s); every
check below recomputes its numbers independently (numpy on the same matrices, the stored trace, a
second simulation), so none depends on whether the run aborts today.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from study.paper import fig8_diagnosis as fd


# ---------------------------------------------------------------- growth-rate fit (synthetic)
@pytest.mark.parametrize("sigma", [0.07, -0.05])
def test_growth_rate_of_an_oscillation_envelope(sigma):
    t = np.arange(0.0, 80.0, 0.01)
    x = 0.3 * np.exp(sigma * t) * np.sin(0.6 * t + 0.4)
    fit = fd.envelope_growth_rate(t, x)
    assert fit["method"] == "lobe peaks" and fit["points"] >= 10
    assert fit["rate_per_s"] == pytest.approx(sigma, abs=2e-4)
    assert fit["r_squared"] == pytest.approx(1.0, abs=1e-6)
    if sigma > 0:
        assert fit["doubling_time_s"] == pytest.approx(math.log(2.0) / fit["rate_per_s"])
    else:
        assert fit["doubling_time_s"] is None


def test_growth_rate_of_a_monotone_runaway_and_of_a_window():
    t = np.arange(0.0, 30.0, 0.5)
    x = -0.02 * np.exp(0.1426 * t)          # one sign: every sample is on the envelope
    fit = fd.envelope_growth_rate(t, x)
    assert fit["method"] == "samples" and fit["points"] == t.size
    assert fit["rate_per_s"] == pytest.approx(0.1426, rel=1e-10)
    part = fd.envelope_growth_rate(t, x, start_s=10.0, end_s=20.0)
    assert part["start_s"] == 10.0 and part["end_s"] == 20.0 and part["points"] == 21
    assert part["rate_per_s"] == pytest.approx(0.1426, rel=1e-10)


def test_growth_rate_of_an_oscillation_turning_into_a_runaway_uses_record_highs():
    t = np.arange(0.0, 60.0, 0.5)
    x = np.where(t < 30.0, 0.2 * np.sin(0.3 * t), 0.2 * np.exp(0.1 * (t - 30.0)))
    fit = fd.envelope_growth_rate(t, x)
    assert fit["method"] == "record highs"
    running = np.maximum.accumulate(np.abs(x))
    assert fit["points"] == int(np.sum(np.diff(np.concatenate(([0.0], running))) > 0))
    with pytest.raises(ValueError, match="method"):
        fd.envelope_growth_rate(t, x, method="peaks")


def test_describing_function_of_the_saturation():
    assert fd.saturation_describing_function(0.5) == 1.0
    assert fd.saturation_describing_function(1.0) == pytest.approx(1.0)
    values = [fd.saturation_describing_function(r) for r in (1.5, 2.0, 5.0, 50.0)]
    assert all(a > b for a, b in zip(values, values[1:]))
    assert fd.saturation_describing_function(1e4) == pytest.approx(4.0 / (math.pi * 1e4), rel=1e-6)


def test_parse_abort_reads_the_simulation_messages():
    a = fd.parse_abort("fig8_spline: |r| = 2.597 rad/s exceeds 2.0 rad/s at t = 60.00 s")
    assert (a.time_s, a.quantity, a.value, a.limit) == (60.0, "r", 2.597, 2.0)
    a = fd.parse_abort("fig9_circle_3d: |pitch| = 1.500 rad exceeds 1.396 rad at t = 12.50 s")
    assert (a.time_s, a.quantity, a.value, a.limit) == (12.5, "pitch", 1.5, 1.396)
    a = fd.parse_abort("fig8_spline: |yaw_rate| exceeds 2 at t = 57.50 s")
    assert (a.time_s, a.quantity, a.value, a.limit) == (57.5, "yaw_rate", None, 2.0)
    a = fd.parse_abort("fig8_spline: non-finite state ['horizontal_plant.v'] at t = 5.00 s")
    assert (a.time_s, a.quantity) == (5.0, "non-finite state")
    a = fd.parse_abort("fig8_spline: integrator stalled (2100 steps in 5 s before t = 35.00 s; chattering)")
    assert (a.time_s, a.quantity) == (35.0, "integrator stall")
    with pytest.raises(ValueError, match="no abort time"):
        fd.parse_abort("something else")


def test_relaxed_bounds_are_the_widest_allowed():
    from aurv_drake.loops.scenarios import SafetyBounds

    wide = fd.relaxed_bounds(SafetyBounds())
    fields = {f.name: f.metadata for f in dataclasses.fields(SafetyBounds)}
    assert wide.max_abs_rate_rad_s == fields["max_abs_rate_rad_s"]["hi"] > SafetyBounds().max_abs_rate_rad_s
    assert wide.min_depth_m == fields["min_depth_m"]["lo"]


# ---------------------------------------------------------------- the diagnosis of the run at hand
@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    from study.paper.tuning import load_frozen

    out = tmp_path_factory.mktemp("fig8")
    frozen = load_frozen()              # the file may be re-tuned meanwhile: one snapshot for the module
    entry = fd.fig8_diagnosis_section(out, quick=True, frozen=frozen)
    return entry, out, frozen


def _walk(node, where="entry"):
    if isinstance(node, dict):
        for k, v in node.items():
            assert isinstance(k, str), where
            yield from _walk(v, f"{where}.{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _walk(v, f"{where}[{i}]")
    else:
        yield where, node


def test_the_dict_is_json_ready_and_complete(diagnosed):
    entry, out, _ = diagnosed
    json.dumps(entry, allow_nan=False)
    for where, value in _walk(entry):
        assert value is None or isinstance(value, (bool, int, str)) or (
            isinstance(value, float) and math.isfinite(value)), (where, value)
    assert {"scenario", "controller", "plant", "linear", "conditions", "checks", "explanation", "diagnosis",
            "figure", "seed", "report_rate_hz"} <= set(entry)
    assert set(entry["conditions"]) == set(fd.CONDITION_NAMES) == set(entry["linear"])
    assert (out / entry["figure"]).is_file() and entry["figure"] == fd.FIGURE_FILE
    for c in entry["conditions"].values():
        assert {"completed", "abort", "trace", "windows", "onset_s", "grows_first", "growth", "unstable_mode",
                "saturated_fraction", "describing_function"} <= set(c)
        lengths = {len(v) for v in c["trace"].values()}
        assert len(lengths) == 1
        assert set(fd.TRACE_SIGNALS) | {"t", "unstable_mode_ratio"} == set(c["trace"])
        t = np.asarray(c["trace"]["t"])
        np.testing.assert_allclose(np.diff(t), 1.0 / entry["report_rate_hz"])


def test_eigenvalues_against_numpy_on_the_same_matrices(diagnosed):
    from aurv_drake.design.linearization import linearize_plane

    entry, _, _ = diagnosed
    plant = entry["plant"]
    H, G = np.asarray(plant["H"]), np.asarray(plant["G"])
    model = linearize_plane("horizontal")
    np.testing.assert_allclose(H, model.H)
    np.testing.assert_allclose(G, model.G)

    def as_complex(values):
        return np.sort_complex(np.array([v["re"] + 1j * v["im"] for v in values]))

    np.testing.assert_allclose(as_complex(plant["open_loop_eigenvalues"]), np.sort_complex(np.linalg.eigvals(H)))
    lam = np.max(np.linalg.eigvals(H).real)
    if lam > 0:
        assert plant["unstable_eigenvalue_per_s"] == pytest.approx(lam)
        assert plant["no_return_bound_rad_s"] == pytest.approx(plant["max_angle_rad"] / lam)
        w = np.asarray(plant["left_eigenvector"])
        np.testing.assert_allclose(w @ H, lam * w, atol=1e-12)     # left eigenvector, w·G = 1
        assert w @ G == pytest.approx(1.0)
    for name, lin in entry["linear"].items():
        K, k_psi = np.asarray(lin["K"]), lin["heading_gain_per_s"]
        assert list(K) == entry["conditions"][name]["K"]
        np.testing.assert_allclose(as_complex(lin["inner_eigenvalues"]),
                                   np.sort_complex(np.linalg.eigvals(H - np.outer(G, K))), atol=1e-12)
        # [v, r, ψ_E] with δ = -K_v v - K_r (r - r_D), r_D = -K_ψ ψ_E (eq. 29), ψ̇_E = r
        A = np.block([[H - np.outer(G, K), (-G * K[1] * k_psi)[:, None]], [np.array([[0.0, 1.0, 0.0]])]])
        np.testing.assert_allclose(as_complex(lin["cascade_eigenvalues"]), np.sort_complex(np.linalg.eigvals(A)),
                                   atol=1e-12)
        tau = lin["cascade_lag_time_constant_s"]
        B = np.zeros((4, 4))
        B[:2, :2], B[:2, 3], B[2, 1] = H, G, 1.0
        B[3] = [-K[0] / tau, -K[1] / tau, -K[1] * k_psi / tau, -1.0 / tau]
        np.testing.assert_allclose(as_complex(lin["cascade_lag_eigenvalues"]), np.sort_complex(np.linalg.eigvals(B)),
                                   atol=1e-12)
        if lin["critical_saturation_gain"] is not None:
            n = lin["critical_saturation_gain"]
            ratio = lin["critical_command_amplitude_rad"] / plant["max_angle_rad"]
            assert fd.saturation_describing_function(ratio) == pytest.approx(n, abs=1e-9)


def test_abort_time_and_bound_against_the_trace(diagnosed):
    from aurv_drake.simulation import chunk_ends

    entry, _, _ = diagnosed
    for name, c in entry["conditions"].items():
        t = np.asarray(c["trace"]["t"])
        r = np.abs(np.asarray(c["trace"]["yaw_rate"]))
        if c["completed"]:
            assert c["abort"] is None and c["error"] is None
            assert t[-1] == pytest.approx(c["duration_s"])
            continue
        abort = c["abort"]
        assert t[-1] == pytest.approx(abort["time_s"])          # the trace ends at the abort
        assert f"t = {abort['time_s']:.2f} s" in c["error"]
        if abort["quantity"] == "r":
            assert abort["limit"] == c["abort"]["bound_value_of_scenario"]
            assert r[-1] > abort["limit"]
            assert r[-1] == pytest.approx(abort["value"], abs=6e-4)      # the message prints 3 decimals
            assert abort["first_crossing_time_s"] == t[np.flatnonzero(r > abort["limit"])[0]]
            # every earlier health check passed: |r| within the bound at each earlier chunk end
            checks = [e for e in chunk_ends(c["duration_s"]) if e < abort["time_s"]]
            at = np.isin(t, checks)
            assert at.sum() == len(checks) and np.all(r[at] <= abort["limit"])


def test_the_trace_is_the_aborted_runs_samples(diagnosed):
    """The re-run with opened bounds reproduces the run that aborted: compare with a run of the original
    bounds stopped at the last check before the abort."""
    from aurv_drake.simulation import CHECK_INTERVAL_S, simulate

    entry, _, frozen = diagnosed
    setups = fd._setups(frozen, None)
    for name, c in entry["conditions"].items():
        if c["completed"]:
            continue
        run = fd.run_condition(name, setups[name])
        before = c["abort"]["time_s"] - CHECK_INTERVAL_S
        if before <= 0:
            continue
        short = simulate(dataclasses.replace(run.scenario, duration_s=before), setups[name].spec)
        t = np.asarray(c["trace"]["t"])
        for signal in ("yaw_rate", "sway", "rudder_angle"):
            expected = np.interp(t[t <= before], short.time, short[signal])
            np.testing.assert_allclose(np.asarray(c["trace"][signal])[t <= before], expected, rtol=1e-6, atol=1e-9)


def test_trace_derived_numbers_recomputed(diagnosed):
    entry, _, _ = diagnosed
    plant = entry["plant"]
    for name, c in entry["conditions"].items():
        trace = {k: np.asarray(v, dtype=float) for k, v in c["trace"].items()}
        t = trace["t"]
        limit = c["fins"]["max_angle_rad"]
        if plant["left_eigenvector"] is not None:
            w = np.asarray(plant["left_eigenvector"])
            ratio = (w[0] * trace["sway"] + w[1] * trace["yaw_rate"]) / plant["no_return_bound_rad_s"]
            np.testing.assert_allclose(trace["unstable_mode_ratio"], ratio, rtol=1e-5, atol=1e-6)
            assert c["unstable_mode"]["max_ratio"] == pytest.approx(np.max(np.abs(ratio)), rel=1e-5)
            beyond = np.flatnonzero(np.abs(ratio) > 1.0)
            assert c["unstable_mode"]["no_return_time_s"] == (float(t[beyond[0]]) if beyond.size else None)
        first = entry["conditions"][name]["windows"][0]
        inside = t < first["end_s"]
        assert first["max_abs_yaw_rate_rad_s"] == pytest.approx(np.max(np.abs(trace["yaw_rate"][inside])), rel=1e-6)
        on_limit = np.abs(trace["rudder_angle"][inside]) >= limit - 1e-3
        assert first["saturated_fraction"] == pytest.approx(np.mean(on_limit))
        assert c["saturated_fraction"] == pytest.approx(np.mean(np.abs(trace["rudder_angle"]) >= limit - 1e-3))
        fit = fd.envelope_growth_rate(t, trace["yaw_rate"])
        assert c["growth"]["yaw_rate_envelope"]["rate_per_s"] == pytest.approx(fit["rate_per_s"], rel=1e-4, abs=1e-6)
        runaway = c["growth"]["unstable_mode_runaway"]
        if runaway is not None and plant["plant_linear_in_v_r"] and runaway["points"] >= 4:
            # the rudder pinned: z - z_eq grows exactly with the unstable eigenvalue of H_T
            assert runaway["rate_per_s"] == pytest.approx(plant["unstable_eigenvalue_per_s"], rel=1e-3)


def test_explanation_and_sentence_follow_the_checks(diagnosed):
    entry, _, _ = diagnosed
    runs = {(r["tuning"], r["actuator"]): r["completed"] for r in entry["checks"]["runs"]}
    for name, c in entry["conditions"].items():
        own = "ideal" if c["fins"]["time_constant_s"] is None else "servo"
        assert runs[(name, own)] == c["completed"]        # each condition's own run is one of the checks
        assert entry["explanation"]["completes"][name] == {"ideal": runs[(name, "ideal")],
                                                           "servo": runs[(name, "servo")]}
    sentence = fd.diagnosis_sentence(entry)
    assert sentence == entry["diagnosis"] and sentence.count(". ") <= 2
    for name, c in entry["conditions"].items():
        assert f"({name} condition and tuning" in sentence
        if c["completed"]:
            assert "completes the" in sentence
        else:
            assert f"aborts at t = {fd._f(c['abort']['time_s'])} s on {c['abort']['bound']}" in sentence
    for b in entry["checks"]["heading_gain_boundary"]:
        if b["completes_at_per_s"] is not None and b["aborts_at_per_s"] is not None:
            assert b["completes_at_per_s"] < b["aborts_at_per_s"]


def test_report_block(diagnosed, tmp_path):
    from study.report.base import ReportData
    from study.report.fig8 import fig8_diagnosis_html

    entry, out, _ = diagnosed
    (out / "results.json").write_text(json.dumps({"fig8_diagnosis": entry}, allow_nan=False))
    report = ReportData(results={"fig8_diagnosis": entry}, results_path=out / "results.json", series={},
                        timeseries_meta={}, out_dir=out, strict=True)
    html = fig8_diagnosis_html(report)
    assert 'id="fig8-diagnosis"' in html and 'id="fig8-divergence"' in html and "data:image/png;base64," in html
    text = re.sub(r'src="data:[^"]*"', "", html)
    assert not re.search(r"\bnan\b", text, re.IGNORECASE) and "None" not in text
    for c in entry["conditions"].values():
        if not c["completed"]:
            assert "aborts at t = " in html and "point of no return" in html
    empty = ReportData(results={}, results_path=tmp_path / "results.json", series={}, timeseries_meta={},
                       out_dir=tmp_path, strict=True)
    assert "No diagnosis" in fig8_diagnosis_html(empty)
