"""The state feedback gains of the study: the paper's printed K, our robust design and the nominal LQR."""

from __future__ import annotations

import functools

import numpy as np

from aurv_drake.model.parameters import InfanteParameters

__all__ = ["paper_gains", "proposed_gains", "robust_gain", "nominal_lqr_gain"]


def paper_gains() -> dict[str, np.ndarray]:
    """The printed gains of Section 5 (``aurv_drake.model.paper``): ``{"vertical": K, "horizontal": K}``."""
    from aurv_drake.model import paper

    return {"vertical": np.asarray(paper.VERTICAL["K"], dtype=float),
            "horizontal": np.asarray(paper.HORIZONTAL["K"], dtype=float)}


def proposed_gains(percent: float = 10.0, parameters: InfanteParameters | None = None) -> dict[str, np.ndarray]:
    """The proposed robust gains: ``aurv_drake.design.synthesis.design_robust_gain`` on the
    ±``percent`` polytope of each plane (``aurv_drake.design.linearization.polytope_vertices``),
    with the synthesis module's default weights.  About 40 ms (two small SDPs) the first time for
    given arguments, then cached (new arrays on every call).
    """
    from aurv_drake.model.controllers import PLANE_STATE_NAMES

    return {plane: robust_gain(plane, [1.0] * len(PLANE_STATE_NAMES[plane]), percent, parameters)
            for plane in ("vertical", "horizontal")}


@functools.lru_cache(maxsize=256)
def _robust_gain(plane: str, multipliers: tuple[float, ...], percent: float,
                 parameters: InfanteParameters | None) -> tuple[float, ...]:
    from aurv_drake.design.linearization import polytope_vertices
    from aurv_drake.design.synthesis import DesignWeights, default_weights, design_robust_gain

    base = default_weights(plane)
    weights = DesignWeights(state=tuple(float(q) * float(m) for q, m in zip(base.state, multipliers)),
                            input=base.input, rationale="tuned multipliers of the default Q")
    design = design_robust_gain(polytope_vertices(plane, percent, parameters), weights=weights)
    return tuple(float(k) for k in np.asarray(design.K, dtype=float).reshape(-1))


def robust_gain(plane: str, multipliers, percent: float | None = None,
                parameters: InfanteParameters | None = None) -> np.ndarray:
    """The robust gain K of ``plane`` on the ±``percent`` polytope (default: the paper's 10 %) of
    ``parameters`` (default: nominal), designed with the default Q times ``multipliers`` (one per state
    of the plane) and the default R; cached (new arrays on every call).

    Raises
    ------
    ValueError, RuntimeError
        An infeasible or uncertified design (:func:`aurv_drake.design.synthesis.design_robust_gain`).
    """
    from aurv_drake.model import paper

    percent = paper.UNCERTAINTY_PERCENT if percent is None else float(percent)
    return np.array(_robust_gain(plane, tuple(float(m) for m in multipliers), percent, parameters))


def nominal_lqr_gain(plane: str, weights=None, parameters: InfanteParameters | None = None,
                     operating_point=None) -> np.ndarray:
    """LQR gain of one plane from Drake's ``LinearQuadraticRegulator``.

    On the nominal linearization (:func:`aurv_drake.design.linearization.linearize_plane`,
    Section 5's operating point by default) with the weights of the robust
    design (:func:`aurv_drake.design.synthesis.default_weights`), so "lqr" differs
    from "proposed" only in ignoring the polytope.

    Returns
    -------
    ndarray, shape (n,)
        K of u = -K x [rad per state unit].
    """
    from pydrake.systems.controllers import LinearQuadraticRegulator

    from aurv_drake.design.linearization import linearize_plane
    from aurv_drake.design.synthesis import default_weights

    weights = weights or default_weights(plane)
    model = linearize_plane(plane, parameters, operating_point)
    n = model.H.shape[0]
    K, _ = LinearQuadraticRegulator(model.H, model.G.reshape(n, 1), weights.Q, weights.R)
    return np.asarray(K, dtype=float).reshape(n)
