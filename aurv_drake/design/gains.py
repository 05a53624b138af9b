"""The two state feedback gains of the study: the paper's printed K and our robust design."""

from __future__ import annotations

import numpy as np

from aurv_drake.model.parameters import InfanteParameters

__all__ = ["paper_gains", "proposed_gains"]


def paper_gains() -> dict[str, np.ndarray]:
    """The printed gains of Section 5 (``aurv_drake.model.paper``): ``{"vertical": K, "horizontal": K}``."""
    from aurv_drake.model import paper

    return {"vertical": np.asarray(paper.VERTICAL["K"], dtype=float),
            "horizontal": np.asarray(paper.HORIZONTAL["K"], dtype=float)}


def proposed_gains(percent: float = 10.0, parameters: InfanteParameters | None = None) -> dict[str, np.ndarray]:
    """The proposed robust gains: ``aurv_drake.design.synthesis.design_robust_gain`` on the
    ±``percent`` polytope of each plane (``aurv_drake.design.linearization.polytope_vertices``),
    with the synthesis module's default weights.  About 40 ms (two small SDPs).
    """
    from aurv_drake.design.linearization import polytope_vertices
    from aurv_drake.design.synthesis import default_weights, design_robust_gain

    return {plane: np.asarray(design_robust_gain(polytope_vertices(plane, percent, parameters),
                                                 weights=default_weights(plane)).K, dtype=float)
            for plane in ("vertical", "horizontal")}
