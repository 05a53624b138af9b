"""The one health check of a running closed loop: finite state inside the scenario's safety bounds.

A loop's state is healthy when every entry is finite and the plant's
|θ| <= ``max_abs_pitch_rad``, ``min_depth_m`` <= z <= ``max_depth_m`` and
|q|, |r| <= ``max_abs_rate_rad_s`` (a :class:`~aurv_drake.loops.scenarios.SafetyBounds`).
:class:`HealthCheck` applies it to one state (Drake's ``Simulator`` runs of
:mod:`aurv_drake.simulation`, with a message naming the quantity) and to a
batch of states (the Monte Carlo of :mod:`aurv_drake.fast.monte_carlo`, a mask).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np

__all__ = ["PLANT_NAMES", "health_indices", "HealthCheck", "finite_columns"]

#: Names of the plant systems in the scenario diagrams (their states are checked).
PLANT_NAMES = ("vertical_plant", "horizontal_plant", "vehicle")


def health_indices(state_names: Sequence[str]) -> dict[str, int]:
    """Indices of the plant's θ, z, q, r among ``"system.state"`` names."""
    result = {}
    for i, name in enumerate(state_names):
        system, _, state = name.partition(".")
        if system in PLANT_NAMES and state in ("theta", "z", "q", "r"):
            result[state] = i
    return result


class HealthCheck:
    """The safety bounds of ``bounds`` on the states named ``state_names``.

    Parameters
    ----------
    state_names : sequence of ``"system.state"``
    bounds : SafetyBounds
    """

    def __init__(self, state_names: Sequence[str], bounds):
        self.state_names = tuple(state_names)
        self.bounds = bounds
        self.indices = health_indices(self.state_names)
        self._rows = np.array([self.indices.get(q, -1) for q in ("theta", "z", "q", "r")], dtype=np.int64)
        self._limits = np.array([bounds.max_abs_pitch_rad, bounds.min_depth_m, bounds.max_depth_m,
                                 bounds.max_abs_rate_rad_s], dtype=float)

    def valid(self, x: np.ndarray) -> np.ndarray:
        """``(batch,)`` True where the state column ``x[:, k]`` is healthy (``x`` is (n,) or (n, batch)).

        A batch of :data:`_COMPILED_FROM` draws or more is checked in two compiled passes
        (:func:`finite_columns`, :data:`_BOUNDS_SOURCE`: the same comparisons)."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 2 and x.shape[1] >= _COMPILED_FROM and x.flags.c_contiguous:
            ok = finite_columns(x)
            _compiled(_BOUNDS_SOURCE, "bounds_columns",
                      "void(float64[:, ::1], int64[::1], float64[::1], boolean[::1])")(x, self._rows, self._limits, ok)
            return ok
        index, bounds = self.indices, self.bounds
        ok = np.all(np.isfinite(x), axis=0)
        if "theta" in index:
            ok &= np.abs(x[index["theta"]]) <= bounds.max_abs_pitch_rad
        if "z" in index:
            ok &= (x[index["z"]] >= bounds.min_depth_m) & (x[index["z"]] <= bounds.max_depth_m)
        for quantity in ("q", "r"):
            if quantity in index:
                ok &= np.abs(x[index[quantity]]) <= bounds.max_abs_rate_rad_s
        return ok

    def violation(self, x: np.ndarray, t: float) -> str | None:
        """What is wrong with the single state ``x`` at time ``t`` [s], or None if it is healthy."""
        x = np.asarray(x, dtype=float)
        index, bounds = self.indices, self.bounds
        if not np.all(np.isfinite(x)):
            bad = [self.state_names[i] for i in np.flatnonzero(~np.isfinite(x))]
            return f"non-finite state {bad} at t = {t:.2f} s"
        if "theta" in index and abs(x[index["theta"]]) > bounds.max_abs_pitch_rad:
            return (f"|pitch| = {abs(x[index['theta']]):.3f} rad exceeds {bounds.max_abs_pitch_rad:.3f} rad "
                    f"at t = {t:.2f} s")
        if "z" in index and not bounds.min_depth_m <= x[index["z"]] <= bounds.max_depth_m:
            return (f"depth {x[index['z']]:.2f} m outside [{bounds.min_depth_m}, {bounds.max_depth_m}] m "
                    f"at t = {t:.2f} s")
        for quantity in ("q", "r"):
            if quantity in index and abs(x[index[quantity]]) > bounds.max_abs_rate_rad_s:
                return (f"|{quantity}| = {abs(x[index[quantity]]):.3f} rad/s exceeds {bounds.max_abs_rate_rad_s} "
                        f"rad/s at t = {t:.2f} s")
        return None


#: Draws from which :meth:`HealthCheck.valid` and :func:`finite_columns` use their compiled passes.
_COMPILED_FROM = 32
#: ``np.all(np.isfinite(x), axis=0)`` of a batch in one pass (numba).
_FINITE_SOURCE = """
import numpy as np


def finite_columns(x, out):
    for j in range(x.shape[1]):
        out[j] = True
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            if not np.isfinite(x[i, j]):
                out[j] = False
"""
#: The bounds of :meth:`HealthCheck.valid` ANDed into ``out`` in one pass (numba): the same comparisons
#: as the numpy code (a NaN fails each); ``rows`` are θ, z, q, r (-1: absent), ``limits`` max |θ|,
#: min z, max z, max |rate|.
_BOUNDS_SOURCE = """
def bounds_columns(x, rows, limits, out):
    for j in range(x.shape[1]):
        if rows[0] >= 0 and not abs(x[rows[0], j]) <= limits[0]:
            out[j] = False
        if rows[1] >= 0 and not (x[rows[1], j] >= limits[1] and x[rows[1], j] <= limits[2]):
            out[j] = False
        for k in (2, 3):
            if rows[k] >= 0 and not abs(x[rows[k], j]) <= limits[3]:
                out[j] = False
"""


@lru_cache(maxsize=2)
def _compiled(source: str, function: str, signature: str):
    import hashlib

    from aurv_drake.fast.kernels import compiled_functions

    name = "aurv_health_" + hashlib.sha256(source.encode()).hexdigest()[:24]
    return compiled_functions(name, source, (function,), signature)[0]


def finite_columns(x: np.ndarray) -> np.ndarray:
    """``np.all(np.isfinite(x), axis=0)``; one compiled pass for a C-contiguous float64 batch."""
    if x.ndim == 2 and x.shape[1] >= _COMPILED_FROM and x.dtype == np.float64 and x.flags.c_contiguous:
        finite = np.empty(x.shape[1], dtype=bool)
        _compiled(_FINITE_SOURCE, "finite_columns", "void(float64[:, ::1], boolean[::1])")(x, finite)
        return finite
    return np.all(np.isfinite(x), axis=0)
