"""Performance metrics of the scenario runs: the one module that defines them.

Every metric of the study is defined here once, for a single run and for a
batch of runs alike: a signal is an array whose *last* axis is time (shape
``(N,)`` for one run, ``(..., N)`` for a batch, on a common time grid
``t`` of shape ``(N,)``).  On a 1-D signal the functions return Python
floats (``None`` for a time never reached); on a batch, arrays (NaN for a
time never reached).  The Monte Carlo (:mod:`aurv_drake.fast.monte_carlo`) feeds
its batch to :class:`WindowedStats` (:class:`aurv_drake.loops.mission_metrics.MissionStats`) one sample at a
time (so no time series is stored); the functions below feed a whole series
at once to the same classes, so both paths compute the same numbers.

Integrals use the trapezoidal rule on the sampled series (uniform samples
every ``IntegratorSettings.sample_period_s``), restricted to a *window*: an
interval between two consecutive samples counts if both samples lie in the
window (so a union of windows is never bridged).  The RMS over a window is
sqrt(∫ e² dt / (its length)), the length being the sum of the counted
intervals.  Errors are

* Figs. 5, 6: depth error z_e = z - z_D [m] (eq. 21),
* Fig. 7: heading error ψ_E = wrap(ψ - ψ_D) [rad] (eq. 23),
* Figs. 8, 9: cross-track error y_f/t [m] (eq. 34), plus for Fig. 9 the depth
  error z - z_D [m].

**Transient windows.** Every scenario declares ``transient_s``.  For a step
schedule (Figs. 5, 7) the transient is counted from every step start: the
*after-transient* window is the union over the steps of
[start + transient_s, next start) (the last step to the end of the run).
Otherwise (Figs. 6, 8, 9) it is t >= transient_s
(:func:`after_transient_intervals`).  Keys ending in ``after_transient`` are
taken over that window; the others over the whole run.

The control is the fin angle after the servo (stern plane δs, rudder δr,
both for Fig. 9).  Fin rates are finite differences of the samples,
δ̇_i = (δ_{i+1} - δ_i) / (t_{i+1} - t_i); a *direction reversal* is a
change of the sign of the fin's motion by more than
:data:`REVERSAL_HYSTERESIS_RAD` from the last extreme value (so integration
noise does not count).

:data:`METRIC_DEFINITIONS` documents every key with its unit;
:func:`aurv_drake.loops.mission_metrics.scenario_metrics` computes the set that applies to a run
(:mod:`aurv_drake.loops.mission_metrics` applies these definitions to whole missions).  A settling
time that does not exist (|e| is outside the band at the last sample of its
interval) is ``None``.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

__all__ = [
    "METRIC_DEFINITIONS",
    "MISSION_METRIC_NAMES",
    "REVERSAL_HYSTERESIS_RAD",
    "WINDOW_SLACK_S",
    "window_mask",
    "after_transient_intervals",
    "WindowedStats",
    "integral",
    "iae",
    "ise",
    "control_energy",
    "max_abs_error",
    "final_abs_error",
    "rms",
    "fin_rate_rms",
    "max_abs_fin_rate",
    "direction_reversals",
    "step_settling_times",
    "settling_time",
    "band_settling_time",
    "periodic_settling_time",
    "periodic_error_amplitude",
]

#: A fin reversal counts once the fin has moved back by more than this from its last extreme [rad].
REVERSAL_HYSTERESIS_RAD = 1e-3
#: Sample times within this of a window edge count as on the edge [s] (grids are k·h in floating point).
WINDOW_SLACK_S = 1e-9

_AFTER = "after the scenario's transient (union over the steps of [step start + transient_s, next step) " \
         "for Figs. 5, 7; t >= transient_s otherwise)"

#: Every metric key: (unit, definition).  "error unit" is m (Figs. 5, 6, 8, 9) or rad (Fig. 7).
METRIC_DEFINITIONS: dict[str, tuple[str, str]] = {
    # tracking error of the scenario, whole run
    "iae": ("error unit · s", "∫ |e| dt over the run"),
    "ise": ("error unit² · s", "∫ e² dt over the run"),
    "rms_error": ("error unit", "sqrt(∫ e² dt / T) over the run"),
    "max_abs_error": ("error unit", "max |e| over the run"),
    "final_abs_error": ("error unit", "|e| at the last sample"),
    # tracking error after the transient
    "iae_after_transient": ("error unit · s", "∫ |e| dt " + _AFTER),
    "ise_after_transient": ("error unit² · s", "∫ e² dt " + _AFTER),
    "rms_after_transient": ("error unit", "sqrt(∫ e² dt / window length) " + _AFTER),
    "max_abs_error_after_transient": ("error unit", "max |e| " + _AFTER),
    # settling
    "settling_time_s": ("s", "steps (Figs. 5, 7): worst over the steps of the time from a step until |e| stays "
                             "within the scenario's settling band up to the next step; sine (Fig. 6): time from "
                             "t = 0 after which |e| stays within the absolute settling band to the end, for "
                             "at least the last sine period, the phase lag counting as error (None: never)"),
    "periodic_settling_time_s": ("s", "sine tracking (Fig. 6): time after which |e| stays within 1.05 times "
                                      "its maximum over the last period, i.e. the end of the transient towards "
                                      "the periodic steady state (the phase lag counts as settled)"),
    "periodic_error_amplitude_m": ("m", "sine tracking (Fig. 6): max |e| over the last sine period (the "
                                        "periodic steady-state error, phase lag included)"),
    # vehicle rates and fins
    "pitch_rate_rms": ("rad/s", "RMS of the pitch rate q over the run (Figs. 5, 6)"),
    "pitch_rate_rms_after_transient": ("rad/s", "RMS of the pitch rate q " + _AFTER + " (Figs. 5, 6)"),
    "max_abs_pitch_rate_rad_s": ("rad/s", "max |q| of the pitch rate over the run (Figs. 5, 6)"),
    "control_energy": ("rad² s", "∫ δ² dt over the run (sum over the fins of the scenario)"),
    "max_abs_fin_rad": ("rad", "max |δ| over the fins of the scenario"),
    "fin_rate_rms_after_transient_rad_s": ("rad/s", "sqrt(Σ_fins ∫ δ̇² dt / window length), δ̇ the finite "
                                                    "difference of the samples, " + _AFTER),
    "max_abs_fin_rate_after_transient_rad_s": ("rad/s", "max |δ̇| over the fins (finite differences of the "
                                                        "samples) " + _AFTER),
    "fin_reversals_after_transient": ("count", "direction reversals of the fin angle (hysteresis "
                                               f"{REVERSAL_HYSTERESIS_RAD:g} rad), summed over the fins, "
                                               "counted within each part of the window " + _AFTER),
    "fin_rate_rms_rad_s": ("rad/s", "sqrt(Σ_fins ∫ δ̇² dt / T), δ̇ the finite difference of the samples, "
                                    "over the run (the after-transient metric's definition on the whole run)"),
    "max_abs_fin_rate_rad_s": ("rad/s", "max |δ̇| over the fins (finite differences of the samples) over the run"),
    "fin_reversals": ("count", "direction reversals of the fin angle (hysteresis "
                               f"{REVERSAL_HYSTERESIS_RAD:g} rad), summed over the fins, counted over the whole "
                               "run as one series (step changes included)"),
    # path following (Figs. 8, 9)
    "cross_track_rms_m": ("m", "RMS of y_f/t over the run (time weighted)"),
    "final_cross_track_error_m": ("m", "|y_f/t| at the last sample"),
    "cross_track_rms_after_transient_m": ("m", "RMS of y_f/t after the scenario's transient_s"),
    "max_cross_track_after_transient_m": ("m", "max |y_f/t| after the scenario's transient_s"),
    "final_along_track_error_m": ("m", "|x_f/t| at the last sample"),
    # depth of the 3D mission (Fig. 9)
    "final_depth_error_m": ("m", "|z - z_D| at the last sample (Fig. 9)"),
    "max_depth_error_m": ("m", "max |z - z_D| over the run (Fig. 9)"),
    "max_depth_error_after_transient_m": ("m", "max |z - z_D| after transient_s (Fig. 9)"),
    "depth_iae": ("m s", "∫ |z - z_D| dt over the run (Figs. 9; Monte Carlo missions)"),
    "depth_ise": ("m² s", "∫ (z - z_D)² dt over the run (Fig. 9)"),
    "depth_rms_m": ("m", "RMS of z - z_D over the run (Fig. 9)"),
    "depth_iae_after_transient": ("m s", "∫ |z - z_D| dt after transient_s (Fig. 9)"),
    "depth_ise_after_transient": ("m² s", "∫ (z - z_D)² dt after transient_s (Fig. 9)"),
    "depth_rms_after_transient_m": ("m", "RMS of z - z_D after transient_s (Fig. 9)"),
    "depth_settling_time_s": ("s", "time from t = 0 after which |z - z_D| stays within the scenario's "
                                   "depth_settling_band_m (Fig. 9; None: never)"),
    "stern_energy": ("rad² s", "∫ δs² dt (Fig. 9)"),
    "rudder_energy": ("rad² s", "∫ δr² dt (Fig. 9)"),
    "stern_rate_rms_rad_s": ("rad/s", "sqrt(∫ δ̇s² dt / duration) over the run, δ̇s the finite difference of the "
                                      "samples: how much the stern plane moves (Fig. 9)"),
    # Monte Carlo missions only (aurv_drake.fast.monte_carlo; aurv_drake.loops.mission_metrics.MissionStats)
    "heading_iae": ("rad s", "∫ |wrap(ψ - ψ_D)| dt over the run (Monte Carlo missions)"),
    "window_depth_error_max_m": ("m", "max |z - z_D| over the mission's check windows (closed intervals; "
                                      "Monte Carlo missions)"),
    "window_cross_track_max_m": ("m", "max |y_f/t| for t >= the mission's transient (Monte Carlo missions; "
                                      "= max_cross_track_after_transient_m)"),
}

#: Per-draw metrics of the Monte Carlo missions (:class:`aurv_drake.loops.mission_metrics.MissionStats`; absent
#: signals give NaN).
MISSION_METRIC_NAMES = ("depth_iae", "heading_iae", "cross_track_rms_after_transient_m", "control_energy",
                        "window_depth_error_max_m", "window_cross_track_max_m")


# ---------------------------------------------------------------- windows
def as_time(t) -> np.ndarray:
    """``t`` as a 1-D float array of sample times [s]; ValueError otherwise."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"time must be 1-D, got shape {t.shape}")
    if t.size and np.any(np.diff(t) <= 0):
        raise ValueError("time must be strictly increasing")
    return t


def _arrays(t, y):
    t = as_time(t)
    y = np.asarray(y, dtype=float)
    if y.ndim == 0 or y.shape[-1] != t.size:
        raise ValueError(f"time and values must be of equal length (time on the last axis), got "
                         f"{t.shape} and {y.shape}")
    return t, y


def as_float(value):
    """A 0-d result as a Python float, else the array."""
    value = np.asarray(value, dtype=float)
    return float(value) if value.ndim == 0 else value


def window_mask(t, intervals: Iterable[tuple[float, float]] | None, closed: bool = False) -> np.ndarray:
    """Samples of ``t`` inside the union of ``intervals`` (``None``: every sample).

    Intervals are [t0, t1) (``t1`` may be ``math.inf``), or [t0, t1] if
    ``closed``; edges are widened by :data:`WINDOW_SLACK_S`.
    """
    t = np.asarray(t, dtype=float)
    if intervals is None:
        return np.ones(t.shape, dtype=bool)
    mask = np.zeros(t.shape, dtype=bool)
    for t0, t1 in intervals:
        upper = (t <= t1 + WINDOW_SLACK_S) if closed else (t < t1 - WINDOW_SLACK_S)
        mask |= (t >= t0 - WINDOW_SLACK_S) & upper
    return mask


def _step_schedule(scenario):
    for name in ("depth_steps", "heading_steps"):
        steps = getattr(scenario, name, None)
        if steps:
            return steps
    return None


def after_transient_intervals(scenario) -> tuple[tuple[float, float], ...]:
    """The after-transient window of a scenario as half-open intervals [t0, t1).

    Step schedules: [start + transient_s, next start) for every step (the last
    to ``inf``); otherwise ``((transient_s, inf),)``.
    """
    transient = float(scenario.transient_s)
    steps = _step_schedule(scenario)
    if steps is None:
        return ((transient, math.inf),)
    starts = [float(step[0]) for step in steps]
    ends = starts[1:] + [math.inf]
    return tuple((start + transient, end) for start, end in zip(starts, ends) if start + transient < end)


# ---------------------------------------------------------------- streaming statistics
class WindowedStats:
    """Streaming statistics of one signal over a window of the time axis.

    The single definition of the integral, RMS, maximum and rate metrics:
    feed samples in time order with :meth:`update` (one at a time, as the
    Monte Carlo does, or a whole series at once); an interval between two
    consecutive samples counts if both are inside the window.

    Parameters
    ----------
    shape : tuple
        Shape of one sample (``()`` for one run, ``(batch,)`` for a batch).
    rates : bool
        Also accumulate the finite-difference rate statistics.

    Attributes
    ----------
    integral : ∫ y dt    abs_integral : ∫ |y| dt    square_integral : ∫ y² dt
    duration : length of the counted intervals [s]
    max_abs : max |y| over the samples inside (-inf before the first)
    samples : number of samples inside
    rate_square_integral : ∫ ẏ² dt    max_abs_rate : max |ẏ| (0 before the first interval)
    """

    def __init__(self, shape: tuple = (), rates: bool = False):
        zeros = lambda: np.zeros(shape)  # noqa: E731
        self.integral, self.abs_integral, self.square_integral = zeros(), zeros(), zeros()
        self.duration = 0.0
        self.max_abs = np.full(shape, -np.inf)
        self.samples = 0
        self.rates = rates
        self.rate_square_integral, self.max_abs_rate = zeros(), zeros()
        self._previous = None

    def update(self, t, values, inside=True) -> "WindowedStats":
        """Add samples: ``t`` scalar or (k,), ``values`` of shape ``shape`` or ``shape + (k,)``,
        ``inside`` a bool or (k,) bools (the window membership of each sample)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        values = np.asarray(values, dtype=float)
        if values.shape == self.max_abs.shape:
            values = values[..., None]
        if values.shape[-1] != t.size:
            raise ValueError(f"{t.size} sample times but values of shape {values.shape}")
        inside = np.broadcast_to(np.asarray(inside, dtype=bool), t.shape)
        if t.size == 1 and self._previous is not None:
            return self.update_one(float(t[0]), values[..., 0], bool(inside[0]))
        if inside.any():
            chosen = np.abs(values[..., inside])
            np.maximum(self.max_abs, chosen.max(axis=-1), out=self.max_abs)
            self.samples += int(inside.sum())
        if self._previous is not None:
            t0, y0, in0 = self._previous
            t_all = np.concatenate(([t0], t))
            y_all = np.concatenate((y0[..., None], values), axis=-1)
            in_all = np.concatenate(([in0], inside))
        else:
            t_all, y_all, in_all = t, values, inside
        self._previous = (t[-1], values[..., -1].copy(), bool(inside[-1]))
        if t_all.size < 2:
            return self
        both = in_all[:-1] & in_all[1:]
        if not both.any():
            return self
        dt = np.diff(t_all)[both]
        left, right = y_all[..., :-1][..., both], y_all[..., 1:][..., both]
        self.integral += np.sum(0.5 * (left + right) * dt, axis=-1)
        self.abs_integral += np.sum(0.5 * (np.abs(left) + np.abs(right)) * dt, axis=-1)
        self.square_integral += np.sum(0.5 * (left * left + right * right) * dt, axis=-1)
        self.duration += float(np.sum(dt))
        if self.rates:
            rate = (right - left) / dt
            self.rate_square_integral += np.sum(rate * rate * dt, axis=-1)
            np.maximum(self.max_abs_rate, np.abs(rate).max(axis=-1), out=self.max_abs_rate)
        return self

    def update_one(self, t1: float, right: np.ndarray, in1: bool) -> "WindowedStats":
        """One more sample (the streaming case): the interval formulas of :meth:`update`."""
        t0, left, in0 = self._previous
        if in1:
            np.maximum(self.max_abs, np.abs(right), out=self.max_abs)
            self.samples += 1
        if in0 and in1:
            dt = t1 - t0
            self.integral += 0.5 * (left + right) * dt
            self.abs_integral += 0.5 * (np.abs(left) + np.abs(right)) * dt
            self.square_integral += 0.5 * (left * left + right * right) * dt
            self.duration += dt
            if self.rates:
                rate = (right - left) / dt
                self.rate_square_integral += rate * rate * dt
                np.maximum(self.max_abs_rate, np.abs(rate), out=self.max_abs_rate)
        self._previous = (t1, right.copy(), in1)
        return self

    def rms(self):
        """sqrt(∫ y² dt / duration)."""
        if not self.duration > 0:
            raise ValueError("rms needs at least two samples in the window")
        return as_float(np.sqrt(self.square_integral / self.duration))

    def rate_rms(self):
        """sqrt(∫ ẏ² dt / duration)."""
        if not self.duration > 0:
            raise ValueError("a rate needs at least two samples in the window")
        return as_float(np.sqrt(self.rate_square_integral / self.duration))

    def maximum(self):
        """max |y| over the samples inside."""
        if self.samples == 0:
            raise ValueError("no samples in the requested window")
        return as_float(self.max_abs)


def windowed_stats(t, y, window=None, closed=False, rates=False) -> WindowedStats:
    """The :class:`WindowedStats` of samples ``y`` at times ``t`` inside ``window``."""
    t, y = _arrays(t, y)
    return WindowedStats(y.shape[:-1], rates=rates).update(t, y, window_mask(t, window, closed))


def _window(after, window):
    if after is not None and window is not None:
        raise ValueError("give either after or window, not both")
    return ((float(after), math.inf),) if after is not None else window


# ---------------------------------------------------------------- error statistics
def integral(t, y, window=None):
    """∫ y dt by the trapezoidal rule over ``window`` (intervals, default the whole run;
    0 for fewer than two samples)."""
    return as_float(windowed_stats(t, y, window).integral)


def iae(t, error, window=None):
    """Integral of the absolute error ∫ |e| dt (over ``window`` if given)."""
    return as_float(windowed_stats(t, error, window).abs_integral)


def ise(t, error, window=None):
    """Integral of the squared error ∫ e² dt (over ``window`` if given)."""
    return as_float(windowed_stats(t, error, window).square_integral)


def control_energy(t, *fins, window=None):
    """∫ Σ δ_i² dt over the given fin-angle series [rad² s]."""
    if not fins:
        raise ValueError("control_energy needs at least one fin series")
    return as_float(sum(windowed_stats(t, f, window).square_integral for f in fins))


def max_abs_error(error, t=None, after: float | None = None, window=None):
    """max |e| (only samples with ``t >= after``, or inside ``window``, if given)."""
    error = np.asarray(error, dtype=float)
    window = _window(after, window)
    if window is None:
        t = np.arange(error.shape[-1], dtype=float) if t is None else t
    return windowed_stats(t, error, window).maximum()


def final_abs_error(error):
    """|e| at the last sample."""
    error = np.asarray(error, dtype=float)
    if error.ndim == 0 or error.shape[-1] == 0:
        raise ValueError("empty series")
    return as_float(np.abs(error[..., -1]))


def rms(t, error, after: float | None = None, window=None):
    """Time-weighted RMS sqrt(∫ e² dt / T) (on ``t >= after`` or ``window`` if given)."""
    return windowed_stats(t, error, _window(after, window)).rms()


# ---------------------------------------------------------------- fin smoothness
def _fin_rate_stats(what: str, t, fins, window):
    if not fins:
        raise ValueError(f"{what} needs at least one fin series")
    stats = [windowed_stats(t, f, window, rates=True) for f in fins]
    if not stats[0].duration > 0:
        raise ValueError("a rate needs at least two samples in the window")
    return stats


def fin_rate_rms(t, *fins, window=None):
    """sqrt(Σ_fins ∫ δ̇² dt / window length) of the finite-difference fin rates [rad/s]."""
    stats = _fin_rate_stats("fin_rate_rms", t, fins, window)
    return as_float(np.sqrt(sum(s.rate_square_integral for s in stats) / stats[0].duration))


def max_abs_fin_rate(t, *fins, window=None):
    """max |δ̇| over the fins (finite differences of the samples) [rad/s]."""
    stats = _fin_rate_stats("max_abs_fin_rate", t, fins, window)
    return as_float(np.max([s.max_abs_rate for s in stats], axis=0))


def _reversals_1d(values: Sequence[float], hysteresis: float) -> int:
    """Direction reversals of one contiguous series (hysteresis ``hysteresis``)."""
    if not values:
        return 0
    low = high = values[0]
    direction, extreme, count = 0, values[0], 0
    for x in values[1:]:
        if direction == 0:
            low, high = min(low, x), max(high, x)
            if x - low > hysteresis:
                direction, extreme = 1, high
            elif high - x > hysteresis:
                direction, extreme = -1, low
        elif direction > 0:
            if x > extreme:
                extreme = x
            elif extreme - x > hysteresis:
                count, direction, extreme = count + 1, -1, x
        else:
            if x < extreme:
                extreme = x
            elif x - extreme > hysteresis:
                count, direction, extreme = count + 1, 1, x
    return count


def _segments(mask: np.ndarray) -> list[slice]:
    """Contiguous runs of True in ``mask``."""
    edges = np.diff(np.concatenate(([0], mask.astype(int), [0])))
    return [slice(int(a), int(b)) for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]


def direction_reversals(t, fin, window=None, hysteresis: float = REVERSAL_HYSTERESIS_RAD):
    """Number of direction reversals of a fin angle, counted within each contiguous part of ``window``.

    A reversal is counted when the fin, having moved one way by more than
    ``hysteresis`` [rad], moves back by more than ``hysteresis`` from its
    extreme value.  Returns an int (1-D) or an int array (batch).
    """
    t, fin = _arrays(t, fin)
    if not hysteresis > 0:
        raise ValueError(f"hysteresis must be > 0, got {hysteresis!r}")
    segments = _segments(window_mask(t, window))
    rows = fin.reshape(-1, t.size)
    counts = np.array([sum(_reversals_1d(row[s].tolist(), hysteresis) for s in segments) for row in rows])
    return int(counts[0]) if fin.ndim == 1 else counts.reshape(fin.shape[:-1])


# ---------------------------------------------------------------- settling
def _settle(t, magnitude, band, start, stop) -> np.ndarray:
    """Time from ``start`` after which ``magnitude`` <= band for good within [start, stop); NaN: never."""
    window = window_mask(t, ((start, stop),))
    times, values = t[window], magnitude[..., window]
    if times.size == 0:
        raise ValueError(f"no samples in the interval [{start}, {stop})")
    outside = values > band
    any_outside = outside.any(axis=-1)
    last = times.size - 1 - np.argmax(outside[..., ::-1], axis=-1)
    settled = times[np.minimum(last + 1, times.size - 1)] - start
    result = np.where(any_outside, settled, 0.0)
    return np.where(any_outside & (last == times.size - 1), np.nan, result)


def _none_if_nan(value):
    value = np.asarray(value, dtype=float)
    if value.ndim == 0:
        return None if math.isnan(float(value)) else float(value)
    return value


def step_settling_times(t, error, band: float, step_starts: Sequence[float], end: float | None = None) -> list:
    """Settling time of each step: from ``step_starts[k]`` until |e| <= band for good.

    "For good" means up to the next step start (or ``end``, default the end of
    the run).  ``None`` (NaN in a batch) if |e| > band at the last sample of
    the interval.
    """
    t, error = _arrays(t, error)
    if not band > 0:
        raise ValueError(f"band must be > 0, got {band!r}")
    starts = [float(s) for s in step_starts]
    ends = starts[1:] + [end if end is not None else math.inf]
    magnitude = np.abs(error)
    return [_none_if_nan(_settle(t, magnitude, band, start, stop)) for start, stop in zip(starts, ends)]


def settling_time(t, error, band: float, step_starts: Sequence[float]):
    """Worst settling time over the steps (``None``/NaN if any step never settles)."""
    times = step_settling_times(t, error, band, step_starts)
    if np.ndim(error) == 1:
        return None if any(v is None for v in times) else float(max(times))
    return np.max(np.array(times, dtype=float), axis=0)   # NaN propagates: never settles


def band_settling_time(t, error, band: float, start: float | None = None, hold: float = 0.0):
    """Time from ``start`` (default the first sample) after which |e| stays within ``band`` to the end.

    ``None`` (NaN in a batch) if |e| > band at the last sample, or if it stays
    within the band for less than ``hold`` seconds before the end of the run
    (for a periodic error, ``hold`` = one period: a sine whose amplitude
    exceeds the band must not count as settled because the run ends near one
    of its zeros).
    """
    t, error = _arrays(t, error)
    if not band > 0:
        raise ValueError(f"band must be > 0, got {band!r}")
    start = float(t[0]) if start is None else float(start)
    settled = _settle(t, np.abs(error), band, start, math.inf)
    settled = np.where(t[-1] - (start + settled) < hold - WINDOW_SLACK_S, np.nan, settled)
    return _none_if_nan(settled)


def periodic_error_amplitude(t, error, period: float):
    """max |e| over the last ``period`` of the run (the periodic steady-state error)."""
    t, error = _arrays(t, error)
    if not period > 0:
        raise ValueError(f"period must be > 0, got {period!r}")
    return max_abs_error(error, t, after=float(t[-1]) - period)


def periodic_settling_time(t, error, period: float, margin: float = 0.05):
    """End of the transient of a periodic tracking error.

    The band is ``(1 + margin)`` times max |e| over the last ``period``;
    the result is the time after which |e| stays in the band (``None`` if the
    run is shorter than two periods, so no steady state can be told apart).
    """
    t, error = _arrays(t, error)
    if not period > 0:
        raise ValueError(f"period must be > 0, got {period!r}")
    if t[-1] - t[0] < 2 * period:
        return None if error.ndim == 1 else np.full(error.shape[:-1], np.nan)
    magnitude = np.abs(error)
    band = (1.0 + margin) * np.max(magnitude[..., t >= t[-1] - period], axis=-1)
    outside = magnitude > band[..., None]
    last = t.size - 1 - np.argmax(outside[..., ::-1], axis=-1)
    result = np.where(outside.any(axis=-1), t[np.minimum(last + 1, t.size - 1)] - t[0], 0.0)
    return as_float(result)

