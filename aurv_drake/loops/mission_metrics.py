"""Metrics of whole missions, from the definitions of :mod:`aurv_drake.loops.metrics`.

* :class:`MissionStats` / :func:`mission_metrics`: the per-draw Monte Carlo
  metrics (:data:`~aurv_drake.loops.metrics.MISSION_METRIC_NAMES`), streaming on a
  batch or from sampled series;
* :func:`scenario_metrics`: the summary of one simulated scenario.

Every quantity is one of the functions of :mod:`aurv_drake.loops.metrics`; this
module only applies them to a mission's signals and windows.
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping, Sequence

import numpy as np

from aurv_drake.loops.metrics import (  # noqa: F401
    MISSION_METRIC_NAMES,
    WINDOW_SLACK_S,
    WindowedStats,
    as_float,
    windowed_stats,
    as_time,
    after_transient_intervals,
    band_settling_time,
    control_energy,
    direction_reversals,
    final_abs_error,
    iae,
    ise,
    max_abs_error,
    periodic_error_amplitude,
    periodic_settling_time,
    rms,
    settling_time,
    window_mask,
)

__all__ = ["MissionStats", "mission_metrics", "scenario_metrics"]


# ---------------------------------------------------------------- Monte Carlo missions
class MissionStats:
    """Streaming per-draw metrics of the Monte Carlo missions (:data:`MISSION_METRIC_NAMES`).

    Parameters
    ----------
    signals : iterable of str
        The signals the mission has, among ``depth``, ``desired_depth``,
        ``heading_error``, ``cross_track_error``, ``stern_angle``,
        ``rudder_angle`` (metrics of absent signals are NaN).
    transient_s : float
        Start of the after-transient window of the cross-track metrics [s].
    depth_windows : tuple of (t0, t1)
        Closed windows [s] of ``window_depth_error_max_m``.
    shape : tuple
        Shape of one sample (``(batch,)``).
    """

    def __init__(self, signals: Iterable[str], transient_s: float = 0.0,
                 depth_windows: Sequence[tuple[float, float]] = (), shape: tuple = ()):
        self.signals = frozenset(signals)
        self.transient_s = float(transient_s)
        self.depth_windows = tuple(depth_windows)
        self._shape = shape
        self._depth = WindowedStats(shape)
        self._depth_window = WindowedStats(shape)
        self._heading = WindowedStats(shape)
        self._cross = WindowedStats(shape)
        self._fins = {name: WindowedStats(shape) for name in ("stern_angle", "rudder_angle")}
        self._started = False       # every statistic has a previous sample

    def update(self, t, series: Mapping[str, np.ndarray]) -> "MissionStats":
        """Add samples at times ``t`` (scalar or (k,)); ``series[name]`` of shape ``shape`` (+ ``(k,)``)."""
        if isinstance(t, float) and self._started:
            return self._update_one(t, series)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if {"depth", "desired_depth"} <= self.signals:
            error = np.asarray(series["depth"], dtype=float) - np.asarray(series["desired_depth"], dtype=float)
            self._depth.update(t, error)
            if self.depth_windows:
                self._depth_window.update(t, error, window_mask(t, self.depth_windows, closed=True))
        if "heading_error" in self.signals:
            self._heading.update(t, series["heading_error"])
        if "cross_track_error" in self.signals:
            self._cross.update(t, series["cross_track_error"], window_mask(t, ((self.transient_s, math.inf),)))
        for name, stats in self._fins.items():
            if name in self.signals:
                stats.update(t, series[name])
        self._started = self._started or t.size > 0
        return self

    def _update_one(self, t: float, series: Mapping[str, np.ndarray]) -> "MissionStats":
        """:meth:`update` of one more sample (the Monte Carlo's streaming case): the same
        :meth:`WindowedStats.update_one` arithmetic, without the conversions of a general update."""
        if {"depth", "desired_depth"} <= self.signals:
            error = series["depth"] - series["desired_depth"]
            self._depth.update_one(t, error, True)
            if self.depth_windows:
                self._depth_window.update_one(t, error, _inside(t, self.depth_windows, closed=True))
        if "heading_error" in self.signals:
            self._heading.update_one(t, series["heading_error"], True)
        if "cross_track_error" in self.signals:
            self._cross.update_one(t, series["cross_track_error"], _inside(t, ((self.transient_s, math.inf),)))
        for name, stats in self._fins.items():
            if name in self.signals:
                stats.update_one(t, series[name], True)
        return self

    def result(self) -> dict[str, np.ndarray]:
        """``{metric: array of shape shape}`` (NaN where the mission has no such signal)."""
        nan = np.full(self._shape, np.nan)
        has_depth = {"depth", "desired_depth"} <= self.signals
        has_cross = "cross_track_error" in self.signals and self._cross.samples > 0
        energy = np.zeros(self._shape)
        for name, stats in self._fins.items():
            if name in self.signals:
                energy = energy + stats.square_integral
        return {
            "depth_iae": self._depth.abs_integral.copy() if has_depth else nan.copy(),
            "heading_iae": self._heading.abs_integral.copy() if "heading_error" in self.signals else nan.copy(),
            "cross_track_rms_after_transient_m": (np.sqrt(self._cross.square_integral / self._cross.duration)
                                                  if has_cross and self._cross.duration > 0 else nan.copy()),
            "control_energy": energy,
            "window_depth_error_max_m": (self._depth_window.max_abs.copy()
                                         if has_depth and self.depth_windows and self._depth_window.samples
                                         else nan.copy()),
            "window_cross_track_max_m": self._cross.max_abs.copy() if has_cross else nan.copy(),
        }


def _inside(t: float, intervals, closed: bool = False) -> bool:
    """:func:`~aurv_drake.loops.metrics.window_mask` of one sample time."""
    return any(t >= t0 - WINDOW_SLACK_S and (t <= t1 + WINDOW_SLACK_S if closed else t < t1 - WINDOW_SLACK_S)
               for t0, t1 in intervals)


def mission_metrics(time, series: Mapping[str, np.ndarray], transient_s: float = 0.0,
                    depth_windows: Sequence[tuple[float, float]] = ()) -> dict:
    """:class:`MissionStats` of whole series (time on the last axis): floats for one run, arrays for a batch."""
    time = as_time(time)
    present = [name for name in ("depth", "desired_depth", "heading_error", "cross_track_error",
                                 "stern_angle", "rudder_angle") if name in series]
    shape = np.asarray(series[present[0]]).shape[:-1] if present else ()
    stats = MissionStats(present, transient_s, depth_windows, shape).update(time, series)
    return {key: as_float(value) for key, value in stats.result().items()}


# ---------------------------------------------------------------- per scenario
def _fins(series: Mapping[str, np.ndarray]) -> list[np.ndarray]:
    return [series[name] for name in ("stern_angle", "rudder_angle") if name in series]


def _fin_smoothness(t, fins, window, suffix: str) -> dict:
    """Fin-rate and reversal metrics of ``fins`` over ``window`` (``None``: the whole run).

    Parameters
    ----------
    t : (N,) array
        Sample times [s].
    fins : list of (N,) arrays
        Fin angles after the servo [rad].
    window : intervals or None
        The after-transient intervals, or ``None`` for the whole run.
    suffix : str
        ``"_after_transient"`` or ``""``: the keys are ``fin_rate_rms{suffix}_rad_s`` [rad/s],
        ``max_abs_fin_rate{suffix}_rad_s`` [rad/s] and ``fin_reversals{suffix}`` [count].
    """
    fin_stats = [windowed_stats(t, f, window, rates=True) for f in fins]
    return {
        f"fin_rate_rms{suffix}_rad_s": float(math.sqrt(sum(float(s.rate_square_integral) for s in fin_stats)
                                                       / fin_stats[0].duration)),
        f"max_abs_fin_rate{suffix}_rad_s": float(max(float(s.max_abs_rate) for s in fin_stats)),
        f"fin_reversals{suffix}": int(sum(direction_reversals(t, f, window) for f in fins)),
    }


def _pitch_rate(t, series, window) -> dict:
    """Pitch-rate metrics [rad/s] of Figs. 5, 6: RMS over the run and after the transient, max |q| over the run."""
    q = series["pitch_rate"]
    return {"pitch_rate_rms": rms(t, q), "pitch_rate_rms_after_transient": rms(t, q, window=window),
            "max_abs_pitch_rate_rad_s": max_abs_error(q, t)}


def _basic(t, error, fins, window) -> dict:
    whole = windowed_stats(t, error)
    after = windowed_stats(t, error, window)
    return {
        "iae": as_float(whole.abs_integral),
        "ise": as_float(whole.square_integral),
        "control_energy": control_energy(t, *fins),
        "max_abs_error": whole.maximum(),
        "final_abs_error": final_abs_error(error),
        "max_abs_fin_rad": float(max(np.max(np.abs(f)) for f in fins)),
        "rms_error": whole.rms(),
        "iae_after_transient": as_float(after.abs_integral),
        "ise_after_transient": as_float(after.square_integral),
        "rms_after_transient": after.rms(),
        "max_abs_error_after_transient": after.maximum(),
        **_fin_smoothness(t, fins, window, "_after_transient"),
        **_fin_smoothness(t, fins, None, ""),
    }


def _path(t, series, transient: float) -> dict:
    cross = series["cross_track_error"]
    return {
        "cross_track_rms_m": rms(t, cross),
        "final_cross_track_error_m": final_abs_error(cross),
        "cross_track_rms_after_transient_m": rms(t, cross, after=transient),
        "max_cross_track_after_transient_m": max_abs_error(cross, t, after=transient),
        "final_along_track_error_m": final_abs_error(series["along_track_error"]),
    }


def scenario_metrics(result) -> dict:
    """The metrics of :data:`METRIC_DEFINITIONS` that apply to a run's scenario.

    Parameters
    ----------
    result : :class:`aurv_drake.simulation.SimulationResult` (or anything with
        ``scenario``, ``time`` and ``series``).
    """
    scenario, t, series = result.scenario, np.asarray(result.time, dtype=float), result.series
    name = scenario.name
    fins = _fins(series)
    window = after_transient_intervals(scenario)
    if window_mask(t, window).sum() < 2:
        raise ValueError(f"{name}: fewer than two samples after the transient (transient_s = "
                         f"{scenario.transient_s:g} s, run of {t[-1] - t[0]:g} s)")
    if name == "fig5_depth_steps":
        error = series["depth_error"]
        metrics = _basic(t, error, fins, window)
        metrics["settling_time_s"] = settling_time(
            t, error, scenario.settling_band_m, [step[0] for step in scenario.depth_steps])
        metrics.update(_pitch_rate(t, series, window))
    elif name == "fig6_depth_sine":
        error = series["depth_error"]
        metrics = _basic(t, error, fins, window)
        metrics["settling_time_s"] = band_settling_time(t, error, scenario.settling_band_m,
                                                        hold=scenario.sine_period_s)
        metrics["periodic_settling_time_s"] = periodic_settling_time(t, error, scenario.sine_period_s)
        metrics["periodic_error_amplitude_m"] = periodic_error_amplitude(t, error, scenario.sine_period_s)
        metrics.update(_pitch_rate(t, series, window))
    elif name == "fig7_yaw_steps":
        error = series["heading_error"]
        metrics = _basic(t, error, fins, window)
        metrics["settling_time_s"] = settling_time(
            t, error, scenario.settling_band_rad, [step[0] for step in scenario.heading_steps])
    elif name == "fig8_spline":
        metrics = _basic(t, series["cross_track_error"], fins, window)
        metrics.update(_path(t, series, scenario.transient_s))
    elif name == "fig9_circle_3d":
        metrics = _basic(t, series["cross_track_error"], fins, window)
        metrics.update(_path(t, series, scenario.transient_s))
        depth_error = np.asarray(series["depth"], dtype=float) - np.asarray(series["desired_depth"], dtype=float)
        whole, after = windowed_stats(t, depth_error), windowed_stats(t, depth_error, window)
        metrics.update({
            "final_depth_error_m": final_abs_error(depth_error),
            "max_depth_error_m": whole.maximum(),
            "max_depth_error_after_transient_m": after.maximum(),
            "depth_iae": as_float(whole.abs_integral),
            "depth_ise": as_float(whole.square_integral),
            "depth_rms_m": whole.rms(),
            "depth_iae_after_transient": as_float(after.abs_integral),
            "depth_ise_after_transient": as_float(after.square_integral),
            "depth_rms_after_transient_m": after.rms(),
            "depth_settling_time_s": band_settling_time(t, depth_error, scenario.depth_settling_band_m),
            "stern_energy": control_energy(t, series["stern_angle"]),
            "rudder_energy": control_energy(t, series["rudder_angle"]),
            "stern_rate_rms_rad_s": windowed_stats(t, series["stern_angle"], rates=True).rate_rms(),
        })
    else:
        raise ValueError(f"no metrics defined for scenario {name!r}")
    return metrics
