"""Variance reduction for small failure probabilities: importance sampling toward the polytope's worst vertex.

Plain sampling needs ~ 100 / P draws to see 100 failures; at P ≈ 1e-4 that is
10⁶ missions.  Importance sampling draws from a proposal q that puts more
mass where failures are and weights each draw by the likelihood ratio
w = p(u) / q(u), so that E_q[w · 1(fail)] = P(fail), unbiased whatever q.

The proposal here is an exponential tilt of each coordinate of the unit box:
u_j ∈ [-1, 1] has density q_j(u) = λ_j e^(λ_j u) / (2 sinh λ_j) (λ_j = 0:
uniform), drawn by inverting its CDF from the plain uniform draw, so a draw
still depends only on the seed and its index (bit for bit, any chunking), and

    w(u) = Π_j sinh(λ_j) / (λ_j e^(λ_j u_j)).

Two directions of tilt:

* :func:`worst_vertex_tilt`: toward the worst vertex of the design
  polytope: for each plane, the vertex of ±p % on its two uncertain added
  masses (:data:`aurv_drake.design.linearization.UNCERTAIN_COEFFICIENTS`) at which
  the closed loop of the robust gain has the largest max Re λ; the other 16
  coefficients stay uniform.  Measured on the 120 s circle at ±20 %
  (1,500 draws): 45 failures under the tilt against 44 plain, effective
  sample size 452, so no gain: the nonlinear failures are driven by other
  coefficients (Nv, Yv, Nr, Nds) than the linear design's worst vertex.
* :func:`drivers_tilt`: toward the failures of a plain pilot run: λ_j =
  strength · sign(corr(u_j, failure)) for every coefficient whose
  point-biserial correlation with failure is at least ``threshold`` in size.
  Same case, λ = 1: standard error 0.0020 against 0.0044 for plain
  sampling of the same size (variance / 4.9).  The estimate and its interval are
:func:`study.montecarlo.stats.weighted_proportion`; the check against plain
sampling is in ``tests/test_monte_carlo_stats.py`` (a known probability of
the unit box, and the model's failure probability at ±20 %).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from aurv_drake.model.parameters import HYDRODYNAMIC_COEFFICIENTS

__all__ = ["tilted_from_unit", "worst_vertex", "worst_vertex_tilt", "drivers_tilt"]


def _check_tilt(tilt: Sequence[float]) -> np.ndarray:
    tilt = np.asarray(tilt, dtype=float)
    if tilt.shape != (len(HYDRODYNAMIC_COEFFICIENTS),) or not np.all(np.isfinite(tilt)) or np.abs(tilt).max() > 50:
        raise ValueError(f"tilt must be {len(HYDRODYNAMIC_COEFFICIENTS)} finite numbers in [-50, 50] "
                         f"(one per coefficient of HYDRODYNAMIC_COEFFICIENTS), got {tilt.tolist()}")
    return tilt


def tilted_from_unit(unit: np.ndarray, tilt: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Map plain U(-1, 1) draws ``(n, 20)`` to the tilted proposal; return ``(draws, weights)``.

    Elementwise, so a draw's value and weight do not depend on its batch.
    """
    tilt = _check_tilt(tilt)
    unit = np.asarray(unit, dtype=float)
    v = 0.5 * (unit + 1.0)                               # U(0, 1)
    drawn = unit.copy()
    weight = np.ones(unit.shape[0])
    for j, lam in enumerate(tilt):
        if lam == 0.0:
            continue
        low, high = math.exp(-lam), math.exp(lam)
        u = np.log(low + v[:, j] * (high - low)) / lam
        u = np.clip(u, -1.0, 1.0)
        drawn[:, j] = u
        weight = weight * (math.sinh(lam) / lam) * np.exp(-lam * u)
    return drawn, weight


def worst_vertex(percent: float, gains: Mapping[str, np.ndarray] | None = None) -> dict[str, float]:
    """``{coefficient: ±1}`` of the polytope's worst vertex per plane for ``gains`` (default: the ledger's
    proposed gain of :data:`study.paper.setups.ROBUSTNESS_CONDITION`, the gain the study's Monte Carlo flies)."""
    from aurv_drake.design.linearization import UNCERTAIN_COEFFICIENTS, VERTEX_ORDER, polytope_vertices

    if gains is None:
        from study.paper.setups import ROBUSTNESS_CONDITION, condition_setup

        gains = condition_setup(ROBUSTNESS_CONDITION, controllers=("proposed",))["proposed"].gains
    signs = {}
    for plane in ("vertical", "horizontal"):
        K = np.asarray(gains[plane], dtype=float).reshape(1, -1)
        vertices = polytope_vertices(plane, percent)
        worst = max(range(len(vertices)), key=lambda i: np.linalg.eigvals(
            vertices[i].H - vertices[i].G.reshape(-1, 1) @ K).real.max())
        for name, sign in zip(UNCERTAIN_COEFFICIENTS[plane], VERTEX_ORDER[plane][worst]):
            signs[name] = float(sign)
    return signs


def worst_vertex_tilt(strength: float, percent: float = 20.0, gains=None) -> tuple[float, ...]:
    """The tilt vector: ``strength`` toward :func:`worst_vertex` on its four coefficients, 0 elsewhere."""
    if not (math.isfinite(strength) and 0 < strength <= 50):
        raise ValueError(f"importance strength must be in (0, 50], got {strength!r}")
    signs = worst_vertex(percent, gains)
    return tuple(float(strength * signs.get(name, 0.0)) for name in HYDRODYNAMIC_COEFFICIENTS)


def drivers_tilt(unit: np.ndarray, failed, strength: float, threshold: float = 0.1) -> tuple[float, ...]:
    """The tilt toward the failures of a plain pilot run (module docstring).

    Parameters
    ----------
    unit : ndarray, shape (n, 20)
        The pilot's plain U(-1, 1) draws.
    failed : array of bool, shape (n,)
        Its failures (e.g. not successful).
    strength : float
        |λ| of the tilted coordinates, in (0, 50].
    threshold : float
        Smallest |correlation| tilted, in (0, 1); if none reaches it, the most correlated coefficient is.
    """
    if not (math.isfinite(strength) and 0 < strength <= 50):
        raise ValueError(f"importance strength must be in (0, 50], got {strength!r}")
    if not 0 < threshold < 1:
        raise ValueError(f"threshold must be in (0, 1), got {threshold!r}")
    unit = np.asarray(unit, dtype=float)
    failed = np.asarray(failed, dtype=float)
    if unit.shape != (failed.size, len(HYDRODYNAMIC_COEFFICIENTS)):
        raise ValueError(f"unit must have shape ({failed.size}, {len(HYDRODYNAMIC_COEFFICIENTS)}), got {unit.shape}")
    if failed.sum() < 3:
        raise ValueError(f"the pilot run has {int(failed.sum())} failures; at least 3 are needed to find their "
                         "drivers (more pilot draws, or the worst-vertex direction)")
    correlation = np.zeros(unit.shape[1])
    for j in range(unit.shape[1]):
        if np.std(unit[:, j]) > 0 and np.std(failed) > 0:
            correlation[j] = np.corrcoef(unit[:, j], failed)[0, 1]
    chosen = np.abs(correlation) >= threshold
    if not chosen.any():
        chosen[np.argmax(np.abs(correlation))] = True
    return tuple(float(strength * np.sign(c)) if pick else 0.0 for c, pick in zip(correlation, chosen))
