"""The time series the report draws: their format, saving, loading and validation.

Time-series format
------------------
The study saves the simulated signals once per study condition, in
``report/timeseries.npz`` (condition ``paper``) and
``report/timeseries_<condition>.npz`` (e.g. ``realistic``) with the same
format (:func:`save_timeseries`), and the report draws every curve from
those files (:func:`load_timeseries`).  Logically it is a nested mapping::

    {scenario: {controller: {signal: 1-D float array}}}

* ``scenario`` is a scenario name (``"fig5_depth_steps"``, ``"fig6_depth_sine"``,
  ``"fig7_yaw_steps"``, ``"fig8_spline"``, ``"fig9_circle_3d"``);
* ``controller`` is ``"proposed"`` (our gain), ``"proposed_corrected"`` (the
  corrected laws), ``"paper_gain"`` (the paper's printed gain), ``"anfsmc"``,
  ``"lqr"``, ...; the reserved entry ``"path"``
  holds the desired geometric path (signals ``x``, ``y`` and, in 3D, ``z``,
  NED [m]) and has no time;
* every controller entry has ``"t"`` [s], strictly increasing, and signals of
  the same length, named as the series of :mod:`aurv_drake.loops.diagrams`
  (``depth``, ``desired_depth``, ``depth_error``, ``pitch_rate``, ``pitch``,
  ``stern_angle``, ``heading``, ``desired_heading``, ``heading_error``,
  ``yaw_rate``, ``rudder_angle``, ``x``, ``y``, ``along_track_error``,
  ``cross_track_error``, ``path_x``, ``path_y``, ...).  SI units: m, s, rad,
  rad/s (figures convert angles to degrees).  :data:`study.report.figures.FIGURES` lists
  the signals each panel needs.

On disk the archive is flat: key ``"<scenario>/<controller>/<signal>"`` ->
array, plus ``"__meta__"``, a JSON string with ``{"schema": 1,
"synthetic": bool, ...}``.  It loads without pickle.  Signals may be stored
as float32 and downsampled (:func:`resample`) -- 2 Hz is plenty for the
paper's 600 s plots; the 3D replay uses the Fig. 9 series at their own rate.

``synthetic`` must be true for test fixtures; the report then carries a
banner saying so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

__all__ = ["SCHEMA_VERSION", "PATH_ENTRY", "PRIMARY_CONDITION", "TimeSeries", "condition_file", "save_timeseries",
           "load_timeseries", "validate_timeseries", "resample", "timeseries_from_runs"]

SCHEMA_VERSION = 1
#: Reserved controller entry holding the desired path geometry.
PATH_ENTRY = "path"
#: The condition drawn first (timeseries.npz); the others are in timeseries_<condition>.npz.
PRIMARY_CONDITION = "paper"
_META_KEY = "__meta__"


def condition_file(timeseries_path, condition: str) -> Path:
    """The file of ``condition``'s time series beside ``timeseries_path`` (the primary condition's file)."""
    path = Path(timeseries_path)
    return path if condition == PRIMARY_CONDITION else path.with_name(f"timeseries_{condition}.npz")


# ----------------------------------------------------------------------
@dataclass(frozen=True)
class TimeSeries:
    """A loaded time-series archive: ``series[scenario][controller][signal]`` and ``meta``."""

    series: dict
    meta: dict

    @property
    def synthetic(self) -> bool:
        return bool(self.meta.get("synthetic", False))


def validate_timeseries(series: Mapping) -> None:
    """Check the nested mapping against the format of the module docstring.

    Raises
    ------
    ValueError
        Naming the entry: a name containing "/", a controller without ``t``,
        non-increasing ``t``, a signal of another length, a non-finite or
        non-1-D array.
    """
    for scenario, controllers in series.items():
        if "/" in scenario or not isinstance(controllers, Mapping):
            raise ValueError(f"scenario {scenario!r}: names must not contain '/' and must map controllers")
        for controller, signals in controllers.items():
            where = f"{scenario}/{controller}"
            if "/" in controller or not isinstance(signals, Mapping) or not signals:
                raise ValueError(f"{where}: a non-empty mapping of signals without '/' is required")
            arrays = {}
            for name, values in signals.items():
                array = np.asarray(values, dtype=float)
                if "/" in name or array.ndim != 1:
                    raise ValueError(f"{where}/{name}: signals are 1-D arrays with names without '/'")
                if not np.all(np.isfinite(array)):
                    raise ValueError(f"{where}/{name}: contains NaN or infinite values")
                arrays[name] = array
            if controller == PATH_ENTRY:
                lengths = {len(a) for a in arrays.values()}
                if len(lengths) != 1 or not {"x", "y"} <= set(arrays):
                    raise ValueError(f"{where}: the path needs x, y (and z) of one length")
                continue
            if "t" not in arrays:
                raise ValueError(f"{where}: no time signal 't'")
            t = arrays["t"]
            if t.size < 2 or not np.all(np.diff(t) > 0):
                raise ValueError(f"{where}/t: needs at least two strictly increasing times")
            for name, array in arrays.items():
                if array.shape != t.shape:
                    raise ValueError(f"{where}/{name}: length {array.size}, but t has {t.size}")


def save_timeseries(path, series: Mapping, *, synthetic: bool = False, dtype=np.float32, **meta) -> Path:
    """Write ``series`` (see the module docstring) to a ``.npz`` archive.

    Parameters
    ----------
    path : str or Path
    series : mapping ``{scenario: {controller: {signal: array}}}``
    synthetic : bool
        True for made-up data (test fixtures); shown as a banner in the report.
    dtype : numpy dtype
        Storage type of the signals (float32 halves the file; times are
        always float64).
    **meta
        Further JSON-serializable metadata (e.g. ``sample_rate_hz``).

    Returns
    -------
    Path
    """
    validate_timeseries(series)
    arrays = {}
    for scenario, controllers in series.items():
        for controller, signals in controllers.items():
            for name, values in signals.items():
                kind = np.float64 if name == "t" else dtype
                arrays[f"{scenario}/{controller}/{name}"] = np.asarray(values, dtype=kind)
    header = dict(meta, schema=SCHEMA_VERSION, synthetic=bool(synthetic))
    arrays[_META_KEY] = np.array(json.dumps(header))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from study.atomic import replacing

    with replacing(path, "wb") as handle:       # temp file + os.replace: never a partial archive
        np.savez_compressed(handle, **arrays)
    return path


def load_timeseries(path) -> TimeSeries:
    """Read an archive written by :func:`save_timeseries` (validated)."""
    with np.load(Path(path), allow_pickle=False) as archive:
        meta = json.loads(str(archive[_META_KEY])) if _META_KEY in archive.files else {}
        series: dict = {}
        for key in archive.files:
            if key == _META_KEY:
                continue
            scenario, controller, name = key.split("/", 2)
            series.setdefault(scenario, {}).setdefault(controller, {})[name] = np.asarray(
                archive[key], dtype=float)
    if meta.get("schema", SCHEMA_VERSION) != SCHEMA_VERSION:
        raise ValueError(f"{path}: time-series schema {meta.get('schema')} is not {SCHEMA_VERSION}")
    validate_timeseries(series)
    return TimeSeries(series=series, meta=meta)


def resample(t, signals: Mapping[str, object], rate_hz: float, angles: Sequence[str] = ()) -> dict:
    """Signals linearly interpolated onto a uniform grid of ``rate_hz`` (for saving).

    Parameters
    ----------
    t : array_like
        Increasing sample times [s].
    signals : mapping name -> array_like of len(t)
    rate_hz : float
    angles : names of signals to unwrap before interpolating.

    Returns
    -------
    dict
        ``{"t": grid, name: values}``; the grid starts at ``t[0]`` and ends at or before ``t[-1]``.
    """
    t = np.asarray(t, dtype=float)
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
    grid = np.arange(t[0], t[-1] + 1e-9, 1.0 / rate_hz)
    out = {"t": grid}
    for name, values in signals.items():
        values = np.asarray(values, dtype=float)
        if name in angles:
            values = np.unwrap(values)
        out[name] = np.interp(grid, t, values)
    return out


#: Signals whose samples may wrap at ±π (unwrapped before interpolating).
_WRAPPED = ("heading", "desired_heading", "path_tangent")


def timeseries_from_runs(runs: Mapping[str, Mapping[str, object]], *, rate_hz: float | None = None,
                         signals: Sequence[str] | None = None, paths: Mapping[str, Mapping] | None = None) -> dict:
    """The time-series mapping of this module from simulation results.

    Parameters
    ----------
    runs : mapping
        ``{scenario: {controller: result}}`` where a result has ``.time``
        and ``.series`` (e.g. :class:`aurv_drake.simulation.SimulationResult`,
        from :func:`study.paper.scenario_runs.scenario_runs`).  Failed runs
        (exceptions) are left out: they are recorded in results.json, never
        drawn.
    rate_hz : float, optional
        Resample onto a uniform grid (default: keep the simulation's samples).
    signals : sequence of str, optional
        Series to keep (default: all).
    paths : mapping, optional
        ``{scenario: {"x": ..., "y": ..., "z": ...}}`` desired path geometry,
        stored as the ``"path"`` entry.

    Returns
    -------
    dict
        Ready for :func:`save_timeseries`.
    """
    series: dict = {}
    for scenario, by_controller in runs.items():
        for controller, run in by_controller.items():
            if isinstance(run, BaseException) or run is None:
                continue
            names = [n for n in (signals or run.series) if n in run.series and n != "t"]
            values = {n: np.asarray(run.series[n], dtype=float) for n in names}
            if rate_hz is not None:
                entry = resample(run.time, values, rate_hz, angles=[n for n in names if n in _WRAPPED])
            else:
                entry = {"t": np.asarray(run.time, dtype=float), **values}
            series.setdefault(scenario, {})[controller] = entry
    for scenario, path in (paths or {}).items():
        series.setdefault(scenario, {})[PATH_ENTRY] = {k: np.asarray(v, dtype=float) for k, v in path.items()}
    validate_timeseries(series)
    return series
