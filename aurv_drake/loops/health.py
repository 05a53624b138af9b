"""The one health check of a running closed loop: finite state inside the scenario's safety bounds.

A loop's state is healthy when every entry is finite and the plant's
|θ| <= ``max_abs_pitch_rad``, ``min_depth_m`` <= z <= ``max_depth_m`` and
|q|, |r| <= ``max_abs_rate_rad_s`` (a :class:`~aurv_drake.loops.scenarios.SafetyBounds`).
:class:`HealthCheck` applies it to one state (Drake's ``Simulator`` runs of
:mod:`aurv_drake.simulation`, with a message naming the quantity) and to a
batch of states (the Monte Carlo of :mod:`aurv_drake.fast.monte_carlo`, a mask).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["PLANT_NAMES", "health_indices", "HealthCheck"]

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

    def valid(self, x: np.ndarray) -> np.ndarray:
        """``(batch,)`` True where the state column ``x[:, k]`` is healthy (``x`` is (n,) or (n, batch))."""
        x = np.asarray(x, dtype=float)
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
