"""Linearization of each plane (eq. 19) and its polytope vertices (Section 5).

The paper linearizes eqs. (7)/(16) at [w, q, θ] = [0.1, 0.1, 0.1] and
[v, r] = [0.1, 0.1] with u = 2 m/s and zero fin.  That point is not an
equilibrium (the derivatives are not zero there), so Drake's ``Linearize``
refuses it by default; we use ``FirstOrderTaylorApproximation`` on the
templated plant (Drake's automatic differentiation), and keep the
rate/attitude block of the Jacobian:

    H_T = ∂(ẇ, q̇, θ̇)/∂(w, q, θ),  G_T = ∂(ẇ, q̇, θ̇)/∂δs,  C_T = ∂θ/∂(w, q, θ)

(vertical) and H_T = ∂(v̇, ṙ)/∂(v, r), G_T = ∂(v̇, ṙ)/∂δr, C_T = ∂r/∂(v, r)
(horizontal, eq. 19 with the 2-state model printed in Section 5.1).

The polytope of Section 5 varies the plane's two added-mass coefficients by
±p %: (Zẇ, Mq̇) in the vertical plane (Table 2), (Yv̇, Nṙ) in the horizontal
plane (Table 3).  Vertices are returned in the order the paper prints them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import FirstOrderTaylorApproximation

from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model.plant import SURGE_SPEED, MakeHorizontalPlant, MakeVerticalPlant

__all__ = [
    "LinearModel",
    "Vertex",
    "PLANES",
    "UNCERTAIN_COEFFICIENTS",
    "VERTEX_ORDER",
    "DEFAULT_OPERATING_POINT",
    "linearize_plane",
    "polytope_vertices",
]

PLANES = ("vertical", "horizontal")

#: The two coefficients each plane's polytope varies (Tables 2 and 3).
UNCERTAIN_COEFFICIENTS = {"vertical": ("Zwdot", "Mqdot"), "horizontal": ("Yvdot", "Nrdot")}

#: Sign of the perturbation of each coefficient at each vertex, in the order
#: printed in Section 5: +1 means the coefficient is scaled by (1 + p/100)
#: (more negative added mass), -1 by (1 - p/100).  Found from which printed
#: rows grow and which shrink relative to the nominal H_T.
VERTEX_ORDER = {
    "vertical": ((+1, -1), (+1, +1), (-1, -1), (-1, +1)),
    "horizontal": ((+1, +1), (+1, -1), (-1, +1), (-1, -1)),
}

#: Operating points of Section 5 (the paper calls them equilibria).
DEFAULT_OPERATING_POINT = {"vertical": (0.1, 0.1, 0.1), "horizontal": (0.1, 0.1)}

_REDUCED = {"vertical": 3, "horizontal": 2}
_OUTPUT_INDEX = {"vertical": 2, "horizontal": 1}  # θ, r


@dataclass(frozen=True)
class LinearModel:
    """ẋ = H x + G u, y = C x about ``operating_point`` (eq. 19)."""

    H: np.ndarray
    G: np.ndarray
    C: np.ndarray
    operating_point: tuple[float, ...]


@dataclass(frozen=True)
class Vertex:
    """One polytope vertex: its coefficient values and (H, G)."""

    parameters: dict
    H: np.ndarray
    G: np.ndarray


def _check_plane(plane: str) -> None:
    if plane not in PLANES:
        raise ValueError(f"plane must be one of {PLANES}, got {plane!r}")


def linearize_plane(plane: str, parameters: InfanteParameters | None = None,
                    operating_point=None, speed: float = SURGE_SPEED, fin: float = 0.0) -> LinearModel:
    """Jacobians (H_T, G_T, C_T) of one plane by automatic differentiation.

    Parameters
    ----------
    plane : {"vertical", "horizontal"}
    parameters : InfanteParameters, optional
    operating_point : sequence, optional
        [w, q, θ] (vertical) or [v, r] (horizontal); default Section 5's 0.1s.
        (ψ and the positions do not enter the rates.)
    speed : float
        Surge speed u [m/s].
    fin : float
        Fin angle at the operating point [rad].

    Returns
    -------
    LinearModel
    """
    _check_plane(plane)
    n = _REDUCED[plane]
    point = tuple(float(v) for v in (operating_point if operating_point is not None
                                     else DEFAULT_OPERATING_POINT[plane]))
    if len(point) != n or not np.all(np.isfinite(point)):
        raise ValueError(f"operating_point for the {plane} plane must be {n} finite numbers, got {point}")
    make = MakeVerticalPlant if plane == "vertical" else MakeHorizontalPlant
    system = make(parameters, speed)
    context = system.CreateDefaultContext()
    state = np.zeros(5)
    state[:n] = point
    if plane == "horizontal":
        state[2] = 0.0  # ψ: does not enter (v̇, ṙ)
    context.SetContinuousState(state)
    system.get_input_port(0).FixValue(context, [fin])
    taylor = FirstOrderTaylorApproximation(
        system, context, system.get_input_port(0).get_index(), system.get_output_port(0).get_index())
    H = np.array(taylor.A())[:n, :n]
    G = np.array(taylor.B())[:n, 0]
    C = np.zeros(n)
    C[_OUTPUT_INDEX[plane]] = 1.0
    return LinearModel(H=H, G=G, C=C, operating_point=point)


def polytope_vertices(plane: str, percent: float = 10.0, parameters: InfanteParameters | None = None,
                      operating_point=None, speed: float = SURGE_SPEED) -> list[Vertex]:
    """The four polytope vertices for ±``percent`` on the plane's two coefficients.

    Raises
    ------
    ValueError
        If ``percent`` is negative or non-finite, or so large that an
        effective inertia becomes non-positive (the message names the field).
    """
    _check_plane(plane)
    if not np.isfinite(percent) or percent < 0:
        raise ValueError(f"percent must be a finite number >= 0, got {percent!r}")
    base = parameters or InfanteParameters()
    names = UNCERTAIN_COEFFICIENTS[plane]
    vertices = []
    for signs in VERTEX_ORDER[plane]:
        factors = {name: 1.0 + sign * percent / 100.0 for name, sign in zip(names, signs)}
        scaled = base.scaled(factors)
        model = linearize_plane(plane, scaled, operating_point, speed)
        vertices.append(Vertex(parameters={name: float(getattr(scaled, name)) for name in names},
                               H=model.H, G=model.G))
    return vertices
