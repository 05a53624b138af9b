"""Metrics: closed-form values on synthetic series, transient windows, batches, zero at rest."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from aurv_drake.loops.metrics import (
    METRIC_DEFINITIONS,
    REVERSAL_HYSTERESIS_RAD,
    WindowedStats,
    after_transient_intervals,
    band_settling_time,
    control_energy,
    direction_reversals,
    final_abs_error,
    fin_rate_rms,
    iae,
    integral,
    ise,
    max_abs_error,
    max_abs_fin_rate,
    periodic_error_amplitude,
    periodic_settling_time,
    rms,
    settling_time,
    step_settling_times,
    window_mask,
)
from aurv_drake.loops.mission_metrics import scenario_metrics
from aurv_drake.loops.scenarios import DepthSineScenario, default_scenarios

T = np.linspace(0.0, 10.0, 10001)


def test_integrals_against_closed_forms():
    assert integral(T, np.ones_like(T)) == pytest.approx(10.0)
    assert integral(T, T) == pytest.approx(50.0)
    assert iae(T, -2.0 * np.ones_like(T)) == pytest.approx(20.0)
    assert ise(T, np.sin(T)) == pytest.approx(5.0 - math.sin(20.0) / 4.0, rel=1e-6)
    assert control_energy(T, 0.1 * np.ones_like(T), 0.2 * np.ones_like(T)) == pytest.approx(0.5)
    assert rms(T, np.sin(2 * math.pi * T)) == pytest.approx(1 / math.sqrt(2), rel=1e-6)
    assert rms(T, np.where(T < 5, 10.0, 1.0), after=5.0) == pytest.approx(1.0)
    assert integral([0.0], [3.0]) == 0.0


def test_extrema():
    e = np.sin(T)
    assert max_abs_error(e) == pytest.approx(1.0, abs=1e-6)
    assert max_abs_error(e, T, after=9.0) == pytest.approx(abs(math.sin(10.0)))  # |sin| grows past 3π
    assert final_abs_error(-e) == pytest.approx(abs(math.sin(10.0)))
    with pytest.raises(ValueError):
        max_abs_error(e, T, after=20.0)


def test_input_validation():
    with pytest.raises(ValueError, match="equal length"):
        integral(T, T[:-1])
    with pytest.raises(ValueError, match="increasing"):
        integral(T[::-1], T)
    with pytest.raises(ValueError, match="band"):
        step_settling_times(T, T, 0.0, [0.0])
    with pytest.raises(ValueError, match="at least one"):
        control_energy(T)


def test_settling_time_of_exponential_steps():
    # e = 4 exp(-t/τ) after each step: |e| <= band from t_k + τ ln(4/band).
    tau, band = 2.0, 0.1
    t = np.arange(0.0, 60.0, 1e-3)
    starts = [0.0, 20.0, 40.0]
    error = 4.0 * np.exp(-(t - 20.0 * np.floor(t / 20.0)) / tau)
    expected = tau * math.log(4.0 / band)
    for value in step_settling_times(t, error, band, starts):
        assert value == pytest.approx(expected, abs=2e-3)
    assert settling_time(t, error, band, starts) == pytest.approx(expected, abs=2e-3)
    # A step whose error is still outside the band at its end never settles.
    error[(t >= 40.0) & (t > 59.0)] = 1.0
    assert step_settling_times(t, error, band, starts)[-1] is None
    assert settling_time(t, error, band, starts) is None
    assert step_settling_times(t, np.zeros_like(t), band, starts) == [0.0, 0.0, 0.0]


def _fake_result(name, t=T):
    scenario = default_scenarios()[name]
    zero = np.zeros_like(t)
    series = {key: zero for key in ("depth_error", "heading_error", "cross_track_error", "along_track_error",
                                    "stern_angle", "rudder_angle", "pitch_rate")}
    series["depth"] = np.full_like(t, 10.0)
    series["desired_depth"] = np.full_like(t, 10.0)
    if name in ("fig5_depth_steps", "fig6_depth_sine"):
        series = {k: series[k] for k in ("depth_error", "stern_angle", "pitch_rate")}
    elif name in ("fig7_yaw_steps", "fig8_spline"):
        series = {k: v for k, v in series.items() if k not in ("stern_angle", "depth", "desired_depth")}
    t = np.linspace(0.0, scenario.duration_s, 1201)
    series = {k: np.resize(v, t.shape) for k, v in series.items()}
    return SimpleNamespace(scenario=scenario, time=t, series=series)


@pytest.mark.parametrize("name", sorted(default_scenarios()))
def test_metrics_are_zero_at_rest(name):
    metrics = scenario_metrics(_fake_result(name))
    assert set(metrics) <= set(METRIC_DEFINITIONS)
    for key, value in metrics.items():
        assert value == 0.0, key
    assert ("settling_time_s" in metrics) == (name in ("fig5_depth_steps", "fig6_depth_sine", "fig7_yaw_steps"))
    if name in ("fig8_spline", "fig9_circle_3d"):
        assert {"cross_track_rms_m", "final_cross_track_error_m"} <= set(metrics)
    if name == "fig9_circle_3d":
        assert {"final_depth_error_m", "stern_energy", "rudder_energy"} <= set(metrics)


def test_fig9_metrics_use_the_depth_error():
    result = _fake_result("fig9_circle_3d")
    result.series["depth"] = result.series["depth"] + 0.25
    result.series["cross_track_error"] = np.where(result.time < 150.0, 50.0, 0.5)
    metrics = scenario_metrics(result)
    assert metrics["final_depth_error_m"] == pytest.approx(0.25)
    assert metrics["depth_iae"] == pytest.approx(0.25 * 600.0)
    assert metrics["final_cross_track_error_m"] == pytest.approx(0.5)
    assert metrics["max_cross_track_after_transient_m"] == pytest.approx(0.5)
    assert metrics["cross_track_rms_m"] > 20.0


def test_periodic_settling_time_finds_end_of_transient():
    from aurv_drake.loops.metrics import periodic_settling_time
    t = np.linspace(0.0, 600.0, 6001)
    error = 0.2 * np.sin(2 * np.pi * t / 200.0) + 3.0 * np.exp(-t / 20.0)
    settled = periodic_settling_time(t, error, 200.0)
    # Band 1.05 * 0.2 = 0.21; the last excursion above it is near t = 75 s, where
    # 0.2 sin(0.75 pi) + 3 exp(-3.75) = 0.141 + 0.071 = 0.212 (later peaks stay inside).
    assert 70.0 < settled < 80.0
    assert periodic_settling_time(t[:1000], error[:1000], 200.0) is None
    with pytest.raises(ValueError, match="period"):
        periodic_settling_time(t, error, 0.0)


# ---------------------------------------------------------------- transient windows
def test_after_transient_windows_of_the_default_scenarios():
    scenarios = default_scenarios()
    # Steps: counted from every step start, up to the next step.
    assert after_transient_intervals(scenarios["fig5_depth_steps"]) == ((60.0, 200.0), (260.0, 400.0),
                                                                        (460.0, math.inf))
    assert after_transient_intervals(scenarios["fig7_yaw_steps"]) == ((60.0, 200.0), (260.0, 400.0),
                                                                      (460.0, math.inf))
    assert after_transient_intervals(scenarios["fig6_depth_sine"]) == ((200.0, math.inf),)
    assert after_transient_intervals(scenarios["fig8_spline"]) == ((60.0, math.inf),)
    assert after_transient_intervals(scenarios["fig9_circle_3d"]) == ((150.0, math.inf),)
    t = np.arange(0.0, 600.5, 0.5)
    mask = window_mask(t, after_transient_intervals(scenarios["fig5_depth_steps"]))
    # [60, 200): 280 samples, [260, 400): 280, [460, 600]: 281.
    assert mask.sum() == 841
    assert mask[t == 60.0].all() and not mask[t == 200.0].any() and not mask[t == 259.5].any()
    assert window_mask(t, ((0.0, 10.0),), closed=True).sum() == 21


def test_windowed_integrals_do_not_bridge_the_gaps():
    t = np.arange(0.0, 30.5, 0.5)
    y = np.where((t >= 10.0) & (t < 20.0), 100.0, 2.0)      # large in the gap
    window = ((0.0, 10.0), (20.0, math.inf))
    # Both parts hold y = 2 on intervals of total length 9.5 + 10 = 19.5 s.
    assert integral(t, y, window) == pytest.approx(2.0 * 19.5)
    assert iae(t, -y, window) == pytest.approx(2.0 * 19.5)
    assert ise(t, y, window) == pytest.approx(4.0 * 19.5)
    assert rms(t, y, window=window) == pytest.approx(2.0)
    assert max_abs_error(y, t, window=window) == 2.0
    assert max_abs_error(y) == 100.0


def test_streaming_equals_whole_series():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 50.5, 0.5)
    y = rng.normal(size=(4, t.size))
    inside = window_mask(t, ((10.0, 30.0), (35.0, math.inf)))
    whole = WindowedStats((4,), rates=True).update(t, y, inside)
    stream = WindowedStats((4,), rates=True)
    for k in range(t.size):
        stream.update(t[k], y[:, k], inside[k])
    for name in ("integral", "abs_integral", "square_integral", "max_abs", "rate_square_integral", "max_abs_rate"):
        np.testing.assert_allclose(getattr(stream, name), getattr(whole, name), rtol=1e-12, err_msg=name)
    assert stream.duration == pytest.approx(whole.duration) == pytest.approx(20.0 - 0.5 + 15.0)


def test_mission_stats_of_one_float_sample_at_a_time_are_the_general_updates_bits():
    """The Monte Carlo's streaming fast path (a float time per sample) against update() of (1,) arrays,
    with the transient and a closed depth window whose edges fall on samples."""
    from aurv_drake.loops.mission_metrics import MissionStats

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 40.5, 0.5)
    names = ("depth", "desired_depth", "heading_error", "cross_track_error", "stern_angle", "rudder_angle")
    series = {name: rng.normal(size=(3, t.size)) for name in names}
    runs = []
    for fast in (True, False):
        stats = MissionStats(names, transient_s=10.0, depth_windows=((5.0, 12.5), (30.0, 40.0)), shape=(3,))
        for k in range(t.size):
            stats.update(float(t[k]) if fast else t[k:k + 1], {name: v[:, k] for name, v in series.items()})
        runs.append(stats.result())
    for name in runs[0]:
        assert runs[0][name].tobytes() == runs[1][name].tobytes(), name
    assert np.isfinite(runs[0]["window_depth_error_max_m"]).all()


def test_update_one_sample_at_a_time_is_update_of_the_whole_series():
    """WindowedStats.update_one (the streaming path: one float time per sample) against update() of the whole
    series in one call, with rates, samples in and out of the window, NaN, ±inf and ±0 among the values:
    the maxima, the sample count and where NaN and inf land are the same exactly; the sums to rounding
    (update() sums the intervals with numpy's pairwise sum, update_one adds them one by one)."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 20.5, 0.5)
    y = rng.normal(size=(9, t.size))
    y[0, 5], y[1, 7], y[2, 9:12], y[3, 3], y[4, :] = np.nan, np.inf, -np.inf, -0.0, 0.0
    inside = (t < 4.0) | (t >= 6.5)
    y[5, 10] = np.nan                                       # t = 5 s, outside the window: ignored by both
    y[6, 30] = np.nan                                       # t = 15 s, inside
    assert not inside[10] and inside[30]
    whole = WindowedStats((9,), rates=True).update(t, y, inside)
    stream = WindowedStats((9,), rates=True).update(t[:1], y[:, :1], inside[:1])
    for k in range(1, t.size):
        stream.update_one(float(t[k]), y[:, k].copy(), bool(inside[k]))
    for name in ("integral", "abs_integral", "square_integral", "max_abs", "rate_square_integral", "max_abs_rate"):
        a, b = getattr(stream, name), getattr(whole, name)
        assert np.array_equal(np.isnan(a), np.isnan(b)) and np.array_equal(np.isinf(a), np.isinf(b)), name
        finite = np.isfinite(a)
        np.testing.assert_allclose(a[finite], b[finite], rtol=1e-13, atol=0, err_msg=name)
        if name.startswith("max"):
            assert a.tobytes() == b.tobytes(), name
    assert stream.samples == whole.samples == int(inside.sum())
    assert stream.duration == pytest.approx(whole.duration, rel=1e-15) and whole.duration == pytest.approx(17.0)
    assert np.isnan(stream.max_abs[0]) and np.isinf(stream.max_abs[1]) and stream.max_abs[4] == 0.0
    assert np.isfinite(stream.integral[5]) and np.isnan(stream.integral[6]) and np.isfinite(stream.integral[7:]).all()
    # update() of one sample after the first is update_one: the same bits.
    routed = WindowedStats((9,), rates=True).update(t[:1], y[:, :1], inside[:1])
    for k in range(1, t.size):
        routed.update(t[k], y[:, k], inside[k])
    for name in ("integral", "abs_integral", "square_integral", "max_abs", "rate_square_integral", "max_abs_rate"):
        a, b = getattr(routed, name), getattr(stream, name)
        assert np.array_equal(np.isnan(a), np.isnan(b)) and \
            np.where(np.isnan(a), 0, a).tobytes() == np.where(np.isnan(b), 0, b).tobytes(), name


def test_batch_functions_equal_the_single_run_functions():
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 100.5, 0.5)
    batch = np.cumsum(rng.normal(scale=0.01, size=(3, t.size)), axis=-1) + np.exp(-t / 10.0)
    window = ((20.0, 60.0), (70.0, math.inf))
    checks = {
        "integral": lambda y: integral(t, y, window),
        "iae": lambda y: iae(t, y, window),
        "ise": lambda y: ise(t, y),
        "rms": lambda y: rms(t, y, window=window),
        "max": lambda y: max_abs_error(y, t, window=window),
        "final": final_abs_error,
        "energy": lambda y: control_energy(t, y, 2 * y),
        "rate_rms": lambda y: fin_rate_rms(t, y, window=window),
        "max_rate": lambda y: max_abs_fin_rate(t, y, window=window),
        "reversals": lambda y: direction_reversals(t, y, window),
        "band": lambda y: band_settling_time(t, y, 0.05),
        "steps": lambda y: settling_time(t, y, 0.2, [0.0, 50.0]),
        "amplitude": lambda y: periodic_error_amplitude(t, y, 20.0),
        "periodic": lambda y: periodic_settling_time(t, y, 20.0),
    }
    for name, function in checks.items():
        together = np.asarray(function(batch), dtype=float)
        assert together.shape == (3,), name
        for row in range(3):
            single = function(batch[row])
            single = math.nan if single is None else single
            np.testing.assert_allclose(together[row], single, rtol=1e-12, err_msg=name)


# ---------------------------------------------------------------- fin smoothness
def test_fin_rate_of_a_sine_against_closed_forms():
    a, omega = 0.1, 2 * math.pi / 20.0
    t = np.arange(0.0, 200.0 + 1e-9, 0.01)
    fin = a * np.sin(omega * t)
    assert fin_rate_rms(t, fin) == pytest.approx(a * omega / math.sqrt(2), rel=1e-4)
    assert max_abs_fin_rate(t, fin) == pytest.approx(a * omega, rel=1e-4)
    # Two fins: rates add in quadrature (RMS), the maximum is the larger one.
    assert fin_rate_rms(t, fin, fin) == pytest.approx(a * omega, rel=1e-4)
    assert max_abs_fin_rate(t, fin, 3 * fin) == pytest.approx(3 * a * omega, rel=1e-4)
    # Extremes at t = 5 + 10 k: 20 in [0, 200); the first one is a turn, not a reversal
    # only if the motion started before it -- here it did (rising from 0), so 20 reversals.
    assert direction_reversals(t, fin) == 20
    assert direction_reversals(t, fin, ((100.0, math.inf),)) == 10


def test_direction_reversals_hysteresis():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 100.0, 0.5)
    ramp = 0.001 * t                                  # monotone
    noise = 0.4 * REVERSAL_HYSTERESIS_RAD * rng.uniform(-1, 1, t.size)
    assert direction_reversals(t, ramp) == 0
    assert direction_reversals(t, np.full_like(t, 0.05) + noise) == 0   # noise within the hysteresis
    square = np.where((t // 10) % 2 == 0, 0.0, 2.5 * REVERSAL_HYSTERESIS_RAD)
    assert direction_reversals(t, square) == 8        # 10 plateaus: 9 flips, the first sets the direction
    assert direction_reversals(t, square + noise) == 8
    assert direction_reversals(t, 0.8 * REVERSAL_HYSTERESIS_RAD / 2.5 * square / REVERSAL_HYSTERESIS_RAD) == 0
    # Counted within each part of a window ([0, 45): 4 flips, [55, 100): 4 flips; each part's
    # first flip sets its direction), never across the gap.
    assert direction_reversals(t, square, ((0.0, 45.0), (55.0, math.inf))) == 6
    with pytest.raises(ValueError, match="hysteresis"):
        direction_reversals(t, square, hysteresis=0.0)


# ---------------------------------------------------------------- settling
def test_band_settling_time_is_the_first_sample_after_the_last_exit():
    t = np.arange(0.0, 600.5, 0.5)
    error = 3.0 * np.exp(-t / 20.0) + 0.05
    # |e| <= 0.1 once 3 exp(-t/20) <= 0.05: t = 20 ln 60 = 81.887 s; the last sample outside is
    # 81.5 s, so the error stays in the band from the 82.0 s sample on.
    assert 20 * math.log(60) == pytest.approx(81.887, abs=1e-3)
    assert band_settling_time(t, error, 0.1) == 82.0
    assert band_settling_time(t, -error, 0.1) == 82.0
    assert band_settling_time(t, error, 10.0) == 0.0                   # never outside
    assert band_settling_time(t, error, 0.04) is None                  # the 0.05 offset stays outside
    assert band_settling_time(t, error, 0.1, start=50.0) == 32.0


def test_sine_settling_counts_the_phase_lag_as_error():
    """A lagging sine response never settles in the absolute band, although its transient ends."""
    t = np.arange(0.0, 600.5, 0.5)
    period = 200.0
    lagging = 0.3 * np.sin(2 * np.pi * t / period) + 3.0 * np.exp(-t / 20.0)   # 0.3 m periodic error
    tight = 0.05 * np.sin(2 * np.pi * t / period) + 3.0 * np.exp(-t / 20.0)
    assert periodic_settling_time(t, lagging, period) is not None              # end of the transient exists
    # The run ends at a zero of the sine: |e| is inside the band from 589.5 s, which is not settled
    # unless it holds for a whole period.
    assert band_settling_time(t, lagging, 0.1) == 589.5
    assert band_settling_time(t, lagging, 0.1, hold=period) is None            # it never settles
    assert band_settling_time(t, tight, 0.1, hold=period) == band_settling_time(t, tight, 0.1) < 100.0
    assert periodic_error_amplitude(t, lagging, period) == pytest.approx(0.3, abs=1e-9)  # sin(4.5π) = 1

    def sine_result(error):
        scenario = DepthSineScenario()
        series = {"depth_error": error, "stern_angle": np.zeros_like(t), "pitch_rate": np.zeros_like(t)}
        return SimpleNamespace(scenario=scenario, time=t, series=series)

    lag_metrics, tight_metrics = scenario_metrics(sine_result(lagging)), scenario_metrics(sine_result(tight))
    assert lag_metrics["settling_time_s"] is None
    assert lag_metrics["periodic_settling_time_s"] == periodic_settling_time(t, lagging, period)
    assert lag_metrics["periodic_error_amplitude_m"] == pytest.approx(0.3, abs=1e-9)
    assert tight_metrics["settling_time_s"] == band_settling_time(t, tight, 0.1, hold=period)
    # After one period the exponential has decayed: the after-transient statistics are the sine's.
    assert lag_metrics["max_abs_error_after_transient"] == pytest.approx(0.3 + 3.0 * math.exp(-12.5), abs=1e-9)
    assert lag_metrics["rms_after_transient"] == pytest.approx(0.3 / math.sqrt(2), rel=1e-3)
    assert lag_metrics["iae_after_transient"] == pytest.approx(0.3 * 2 / math.pi * 400.0, rel=1e-3)


# ---------------------------------------------------------------- transient-dominated series
def _steps_result(error, fin=None):
    scenario = default_scenarios()["fig5_depth_steps"]
    t = np.arange(0.0, 600.5, 0.5)
    series = {"depth_error": error(t), "stern_angle": np.zeros_like(t) if fin is None else fin(t),
              "pitch_rate": np.zeros_like(t)}
    return SimpleNamespace(scenario=scenario, time=t, series=series)


def test_after_transient_statistics_separate_tracking_from_the_start():
    """A: 4 m start error gone in 30 s, then 1 cm; B: starts at 0.5 m, keeps a 0.2 m offset.
    Whole-run max and IAE say A is worse; every after-transient statistic says A tracks better."""
    local = lambda t: t - 200.0 * np.minimum(np.floor(t / 200.0), 2.0)     # noqa: E731  time since the step
    a = scenario_metrics(_steps_result(lambda t: 4.0 * np.exp(-local(t) / 5.0) + 0.01))
    b = scenario_metrics(_steps_result(lambda t: 0.3 * np.exp(-local(t) / 5.0) + 0.2))
    assert a["max_abs_error"] > b["max_abs_error"] and a["iae"] > 0.5 * b["iae"]
    assert a["max_abs_error"] == pytest.approx(4.01)
    assert a["max_abs_error_after_transient"] == pytest.approx(0.01 + 4.0 * math.exp(-12.0), rel=1e-6)
    assert b["max_abs_error_after_transient"] == pytest.approx(0.2 + 0.3 * math.exp(-12.0), rel=1e-6)
    assert a["rms_after_transient"] == pytest.approx(0.01, rel=1e-3)
    assert b["rms_after_transient"] == pytest.approx(0.2, rel=1e-3)
    # Window length: 139.5 + 139.5 + 140 s.
    assert a["iae_after_transient"] == pytest.approx(0.01 * 419.0, rel=2e-3)
    assert b["iae_after_transient"] == pytest.approx(0.2 * 419.0, rel=1e-3)


def test_fin_smoothness_is_taken_after_the_transient():
    # A fin that chatters (±5 mrad at every sample) for 30 s after each step, then holds.
    local = lambda t: t - 200.0 * np.minimum(np.floor(t / 200.0), 2.0)     # noqa: E731
    chatter = lambda t: np.where(local(t) < 30.0, 0.005 * (-1.0) ** np.arange(t.size), 0.02)  # noqa: E731
    smooth = scenario_metrics(_steps_result(lambda t: 0 * t, chatter))
    assert smooth["fin_reversals_after_transient"] == 0
    assert smooth["fin_rate_rms_after_transient_rad_s"] == 0.0
    assert smooth["max_abs_fin_rate_after_transient_rad_s"] == 0.0
    # Chatter that lasts the whole run is seen: a reversal at every sample of the window.
    always = scenario_metrics(_steps_result(lambda t: 0 * t, lambda t: 0.005 * (-1.0) ** np.arange(t.size)))
    assert always["fin_reversals_after_transient"] == (280 - 2) + (280 - 2) + (281 - 2)
    assert always["max_abs_fin_rate_after_transient_rad_s"] == pytest.approx(0.01 / 0.5)
    assert always["fin_rate_rms_after_transient_rad_s"] == pytest.approx(0.02)


def test_fin_smoothness_over_the_whole_run_sees_the_transients():
    """The same fin as above (±5 mrad chatter for 30 s after each step, then 0.02 rad): the whole-run
    metrics see the chatter and the jumps that the after-transient ones skip."""
    local = lambda t: t - 200.0 * np.minimum(np.floor(t / 200.0), 2.0)     # noqa: E731
    chatter = lambda t: np.where(local(t) < 30.0, 0.005 * (-1.0) ** np.arange(t.size), 0.02)  # noqa: E731
    result = _steps_result(lambda t: 0 * t, chatter)
    metrics = scenario_metrics(result)
    assert metrics["fin_reversals_after_transient"] == 0
    # 60 samples of chatter per step (0 <= τ < 30 s at 0.5 s): the first step reverses at samples 2..59
    # and at the jump to 0.02 rad (59); the later two also at the drop from 0.02 rad (60 each).
    assert metrics["fin_reversals"] == 59 + 60 + 60
    # Largest rate: the jump from -0.005 to 0.02 rad in one 0.5 s sample.
    assert metrics["max_abs_fin_rate_rad_s"] == pytest.approx(0.025 / 0.5)
    # ∫ δ̇² dt: 3 x 59 chatter intervals at (0.01/0.5)², 3 jumps up at (0.025/0.5)², 2 drops at (0.015/0.5)².
    square_integral = 0.5 * (3 * 59 * 0.02 ** 2 + 3 * 0.05 ** 2 + 2 * 0.03 ** 2)
    assert metrics["fin_rate_rms_rad_s"] == pytest.approx(math.sqrt(square_integral / 600.0), rel=1e-12)
    # Both windows are the definitions of aurv_drake.loops.metrics (the whole run: window None).
    t, fin = result.time, result.series["stern_angle"]
    window = after_transient_intervals(result.scenario)
    assert metrics["fin_rate_rms_rad_s"] == pytest.approx(fin_rate_rms(t, fin), rel=1e-12)
    assert metrics["max_abs_fin_rate_rad_s"] == max_abs_fin_rate(t, fin)
    assert metrics["fin_reversals"] == direction_reversals(t, fin)
    assert metrics["fin_rate_rms_after_transient_rad_s"] == fin_rate_rms(t, fin, window=window)
    assert metrics["max_abs_fin_rate_after_transient_rad_s"] == max_abs_fin_rate(t, fin, window=window)
    assert metrics["fin_reversals_after_transient"] == direction_reversals(t, fin, window)
    # At rest after each step: every whole-run metric counts a smooth fin as smooth.
    still = scenario_metrics(_steps_result(lambda t: 0 * t, lambda t: np.full_like(t, 0.02)))
    assert (still["fin_reversals"], still["max_abs_fin_rate_rad_s"], still["fin_rate_rms_rad_s"]) == (0, 0.0, 0.0)


def test_fin_smoothness_sums_the_fins_of_the_3d_mission():
    """Fig. 9 has both fins: the rate RMS sums their ∫ δ̇² dt, the maximum is over both, reversals add."""
    result = _fake_result("fig9_circle_3d")
    t = result.time                                    # 1201 samples over 600 s: dt = 0.5 s
    result.series["stern_angle"] = 0.01 * t / 600.0                      # a slow ramp: 0 reversals
    result.series["rudder_angle"] = 0.005 * (-1.0) ** np.arange(t.size)  # chatters at every sample
    metrics = scenario_metrics(result)
    assert metrics["fin_reversals"] == t.size - 2
    assert metrics["max_abs_fin_rate_rad_s"] == pytest.approx(0.01 / 0.5)
    rate_square = (0.01 / 600.0) ** 2 + (0.01 / 0.5) ** 2      # per second, both fins
    assert metrics["fin_rate_rms_rad_s"] == pytest.approx(math.sqrt(rate_square), rel=1e-9)


@pytest.mark.parametrize("name", ["fig5_depth_steps", "fig6_depth_sine"])
def test_pitch_rate_over_the_whole_run_and_after_the_transient(name):
    """A pitch rate of 0.2 rad/s during the first 50 s (inside the first transient: 60 s after the step
    for Fig. 5, 200 s for Fig. 6) and 1 mrad/s after: the whole-run largest |q| and RMS see the start,
    the after-transient RMS does not."""
    result = _fake_result(name)
    t = result.time
    assert result.scenario.transient_s > 50.0
    result.series["pitch_rate"] = np.where(t < 50.0, 0.2, 0.001)
    metrics = scenario_metrics(result)
    assert metrics["max_abs_pitch_rate_rad_s"] == pytest.approx(0.2)
    # Trapezoid: 99 intervals at 0.2², one mixed interval (0.2² + 0.001²)/2, the rest at 0.001² (dt 0.5 s).
    square_integral = 0.5 * (99 * 0.04 + 0.5 * (0.04 + 1e-6) + (1200 - 100) * 1e-6)
    assert metrics["pitch_rate_rms"] == pytest.approx(math.sqrt(square_integral / 600.0), rel=1e-12)
    assert metrics["pitch_rate_rms_after_transient"] == pytest.approx(0.001, rel=1e-12)
    assert metrics["max_abs_pitch_rate_rad_s"] == max_abs_error(result.series["pitch_rate"], t)


def test_fig9_depth_settling_and_after_transient_depth_statistics():
    result = _fake_result("fig9_circle_3d")
    t = result.time
    result.series["depth"] = 10.0 + np.where(t < 40.0, 0.5, 0.02)
    metrics = scenario_metrics(result)
    assert metrics["depth_settling_time_s"] == 40.0
    assert metrics["max_depth_error_m"] == pytest.approx(0.5)
    assert metrics["max_depth_error_after_transient_m"] == pytest.approx(0.02)
    assert metrics["depth_rms_after_transient_m"] == pytest.approx(0.02)
    assert metrics["depth_iae_after_transient"] == pytest.approx(0.02 * 450.0)
    assert metrics["depth_iae"] == pytest.approx(0.5 * 39.5 + 0.5 * (0.5 + 0.02) * 0.5 + 0.02 * 560.0)


def test_every_computed_key_is_documented_with_a_unit():
    for name in sorted(default_scenarios()):
        for key in scenario_metrics(_fake_result(name)):
            unit, definition = METRIC_DEFINITIONS[key]
            assert unit and definition, key


def test_a_run_shorter_than_its_transient_is_an_error():
    result = _fake_result("fig9_circle_3d")
    keep = result.time <= 100.0
    short = SimpleNamespace(scenario=result.scenario, time=result.time[keep],
                            series={k: v[keep] for k, v in result.series.items()})
    with pytest.raises(ValueError, match=r"fig9_circle_3d: fewer than two samples after the transient"):
        scenario_metrics(short)


def test_either_metrics_module_imports_first():
    """aurv_drake.loops.mission_metrics builds on aurv_drake.loops.metrics, which does not import it back: each
    imports first in a fresh interpreter (it used to be a circular import)."""
    import subprocess
    import sys

    for module in ("aurv_drake.loops.mission_metrics", "aurv_drake.loops.metrics"):
        done = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr[-500:]
