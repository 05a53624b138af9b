"""Identify the INFANTE coefficients from the matrices printed in Section 5.

``python -m study.paper.identify`` fits the 17 free coefficients of
:class:`aurv_drake.model.parameters.InfanteParameters` (everything but the four
added-mass terms, fixed at their Table 2/3 mid-points, and the unidentifiable
|·|-quadratic damping, held at zero) by nonlinear least squares to all printed
entries of the nominal H_T, G_T and the four vertices of both planes
(100 numbers).  The model is the library's own: every residual is computed
through :func:`aurv_drake.design.linearization.linearize_plane`, i.e. Drake's
automatic differentiation of the plant that the simulations use.

It prints the fitted values, the residual (max and RMS over all entries) and
the 1-sigma uncertainty of each coefficient implied by the paper's rounding
(uniform error of half a unit in the 4th decimal).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from scipy.optimize import least_squares

from aurv_drake.design.linearization import linearize_plane, polytope_vertices
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model import paper
from study.progress import plain_text

__all__ = ["FREE_PARAMETERS", "printed_entries", "model_entries", "identify", "main"]

#: Coefficients fitted (the rest are fixed: Table 2/3 mid-points, g, zero |·| terms).
FREE_PARAMETERS = (
    "mass", "Iy", "Iz", "weight_minus_buoyancy", "zB_buoyancy",
    "Zw", "Zq", "Zds", "Mw", "Mq", "Mds",
    "Yv", "Yr", "Yds", "Nv", "Nr", "Nds",
)

_PLANES = (("vertical", paper.VERTICAL), ("horizontal", paper.HORIZONTAL))


def _flatten(H, G, plane):
    n = 3 if plane == "vertical" else 2
    # The last row of the vertical H (θ̇ = q) and the zero in G are structural.
    return np.concatenate([np.asarray(H)[:2].ravel(), np.asarray(G)[:2]]) if n == 3 else \
        np.concatenate([np.asarray(H).ravel(), np.asarray(G)])


def printed_entries() -> np.ndarray:
    """All printed (non-structural) entries, nominal then vertices, both planes."""
    parts = []
    for plane, data in _PLANES:
        parts.append(_flatten(data["H"], data["G"], plane))
        for vertex in data["vertices"]:
            parts.append(_flatten(vertex["H"], vertex["G"], plane))
    return np.concatenate(parts)


def model_entries(parameters: InfanteParameters) -> np.ndarray:
    """The same entries computed from the model (order of :func:`printed_entries`)."""
    parts = []
    for plane, data in _PLANES:
        nominal = linearize_plane(plane, parameters, data["equilibrium"], paper.SURGE_SPEED)
        parts.append(_flatten(nominal.H, nominal.G, plane))
        for vertex in polytope_vertices(plane, paper.UNCERTAINTY_PERCENT, parameters,
                                        data["equilibrium"], paper.SURGE_SPEED):
            parts.append(_flatten(vertex.H, vertex.G, plane))
    return np.concatenate(parts)


def identify(initial: InfanteParameters | None = None) -> dict:
    """Run the fit; return values, residuals and uncertainties."""
    start = initial or InfanteParameters()
    x0 = np.array([getattr(start, name) for name in FREE_PARAMETERS])
    scale = np.abs(x0)
    target = printed_entries()

    def residual(z):
        params = start.replaced(**dict(zip(FREE_PARAMETERS, z * scale)))
        return model_entries(params) - target

    fit = least_squares(residual, x0 / scale, x_scale=1.0, xtol=1e-12, ftol=1e-14, gtol=1e-12)
    values = fit.x * scale
    res = residual(fit.x)
    # Rounding to 4 decimals: uniform error, sigma = 0.5e-4 / sqrt(3).
    sigma = 0.5e-4 / np.sqrt(3.0)
    jac = fit.jac / scale
    covariance = sigma**2 * np.linalg.pinv(jac.T @ jac)
    return {
        "values": {name: float(v) for name, v in zip(FREE_PARAMETERS, values)},
        "std": {name: float(s) for name, s in zip(FREE_PARAMETERS, np.sqrt(np.diag(covariance)))},
        "max_abs_residual": float(np.max(np.abs(res))),
        "rms_residual": float(np.sqrt(np.mean(res**2))),
        "entries": int(res.size),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--json", action="store_true", help="print JSON only")
    args = parser.parse_args(argv)
    result = identify()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"fitted {len(FREE_PARAMETERS)} coefficients to {result['entries']} printed entries")
    print(f"max |residual| = {result['max_abs_residual']:.3g}, RMS = {result['rms_residual']:.3g}")
    for name in FREE_PARAMETERS:
        print(f"  {name:24s} {result['values'][name]:12.3f}  ± {result['std'][name]:.3g}"
              f"  [{InfanteParameters.unit(name)}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
