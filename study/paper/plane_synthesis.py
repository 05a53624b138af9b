"""The study's synthesis results for one plane: both stacks' designs, the audit and the margins.

Moved out of :mod:`aurv_drake.design.synthesis` (the library holds no study code);
:func:`study.reproduce.synthesis_section` calls it for both planes.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

from aurv_drake.design.synthesis import (DesignWeights, audit_printed_design, default_weights, design_robust_gain,
                                         max_feasible_uncertainty, paper_gain_max_uncertainty)

__all__ = ["synthesis_section"]


def synthesis_section(plane: str, vertices, nominal, vertices_at: Callable[[float], Sequence], *,
                      printed: Mapping[str, Any],
                      weights: DesignWeights | None = None) -> dict:
    """Everything the study reports about synthesis for one plane, JSON-ready.

    Parameters
    ----------
    plane : {"vertical", "horizontal"}
    vertices : sequence of (H, G)
        The vertices used for the designs and the audit (e.g. the paper's
        printed ones, or ``polytope_vertices(plane, 10.0)``).
    nominal : (H, G)
    vertices_at : callable
        ``vertices_at(percent)`` for the margins.
    printed : mapping
        The paper's printed design with keys "P", "Q", "R", "K"
        (``aurv_drake.model.paper.VERTICAL`` / ``HORIZONTAL``).
    weights : DesignWeights, optional
        Default :func:`default_weights` of the plane.

    Returns
    -------
    dict
        ``{"drake", "cvxpy", "paper", "max_uncertainty_percent",
        "paper_gain_max_uncertainty_percent"}``: optimal designs of both stacks
        (Clarabel), the audit of the printed design (with the yaw cascade range
        for the horizontal plane) and the two margins (None when there is none).
    """
    weights = weights or default_weights(plane)
    if printed is None:
        raise ValueError("synthesis_section needs printed= (the paper's P, Q, R, K of the plane, "
                         "e.g. aurv_drake.model.paper.VERTICAL); the library does not import the study")
    drake = design_robust_gain(vertices, nominal, weights=weights, backend="drake")
    cvx = design_robust_gain(vertices, nominal, weights=weights, backend="cvxpy")
    audit = audit_printed_design(printed["P"], printed["Q"], printed["R"], printed["K"], nominal, vertices,
                                 cascade=(plane == "horizontal"))
    return {
        "drake": drake.to_dict(),
        "cvxpy": cvx.to_dict(),
        "paper": audit,
        "max_uncertainty_percent": max_feasible_uncertainty(vertices_at, nominal=nominal),
        "paper_gain_max_uncertainty_percent": paper_gain_max_uncertainty(printed["K"], vertices_at),
    }
