"""Uncertainty margins: the largest polytope (in % of every coefficient) a design method or gain survives.

:func:`max_feasible_uncertainty` bounds what any robust quadratic design can
handle (feasibility of the stabilisation LMI, independent of the weights);
:func:`paper_gain_max_uncertainty` is the vertex-wise eigenvalue margin of a
fixed gain.  Both scan, then bisect (:func:`_largest_passing`), and warn with
:class:`~aurv_drake.design.lmi.UncertaintyCapWarning` when the search bound or the
model's domain caps the answer.
"""

from __future__ import annotations

import warnings
from typing import Callable, Sequence

import numpy as np

from aurv_drake.design.lmi import UncertaintyCapWarning, as_pair, as_pairs, flat_gain, certify
from aurv_drake.design.synthesis_backends import make_problem, stabilize

__all__ = ["is_quadratically_stabilizable", "max_feasible_uncertainty", "paper_gain_max_uncertainty"]


def _largest_passing(test: Callable[[float], bool], upper: float, step: float, tol: float,
                     what: str) -> float | None:
    """Scan [0, upper] by ``step`` for the first failure, then bisect to ``tol``.

    ``test(p)`` returns True (passes), False (fails) and may raise ValueError
    for a p outside the model's domain (treated as a failure, with a warning
    if everything below passed).  Returns None if p = 0 fails.
    """
    if not test(0.0):
        return None
    passed, failed = 0.0, None
    domain = False

    def passes(p):
        nonlocal domain
        try:
            return test(p)
        except ValueError:
            domain = True
            return False

    for p in np.arange(step, upper + 0.5 * step, step):
        p = float(min(p, upper))
        if not passes(p):
            failed = p
            break
        passed = p
    if failed is None:
        warnings.warn(f"{what}: still passing at the search bound {upper} %", UncertaintyCapWarning,
                      stacklevel=3)
        return passed
    while failed - passed > tol:
        mid = 0.5 * (passed + failed)
        if passes(mid):
            passed = mid
        else:
            failed = mid
    if domain:
        warnings.warn(f"{what}: the model is undefined beyond about {failed:.3g} % (vertices_at raised "
                      "ValueError); the margin is capped by the model's domain", UncertaintyCapWarning,
                      stacklevel=3)
    return passed


def is_quadratically_stabilizable(vertices, nominal=None, *, variant: str = "optimal", backend: str = "drake",
                                  solver: str = "clarabel") -> bool:
    r"""Whether the robust LMI is feasible for these vertices.

    Solves the normalised stabilisation LMI (minimise tr X subject to
    :math:`X \succeq I`, :math:`H_i X + X H_i^T - G_i Y - Y^T G_i^T \preceq -I`,
    with :math:`Y = \rho G_0^T` for ``variant="structured"``), which is
    feasible iff the guaranteed-cost LMI of :func:`design_robust_gain` is, for
    any weights.  True only if the solver reports an accurate solution *and*
    the resulting (K = Y X^-1, P = X^-1) passes :func:`certify`.

    Parameters
    ----------
    vertices, nominal, variant, backend, solver
        As in :func:`design_robust_gain`.

    Returns
    -------
    bool
    """
    problem = make_problem(vertices, nominal, None, variant, backend, solver, 1.0)
    K, P, _, ok = stabilize(problem, backend, solver)
    return bool(ok and np.all(np.isfinite(K)) and np.all(np.isfinite(P))
                and certify(K, P, problem.pairs).valid)


def max_feasible_uncertainty(vertices_at: Callable[[float], Sequence], *, nominal=None, variant: str = "optimal",
                             backend: str = "drake", solver: str = "clarabel", upper: float = 100.0,
                             step: float = 5.0, tol: float = 0.05) -> float | None:
    """Largest uncertainty p [%] for which the robust LMI stays feasible.

    Feasibility is :func:`is_quadratically_stabilizable` (independent of the
    weights).  The set of feasible p is scanned by ``step`` from 0, then the
    first change is bisected to ``tol``.

    Parameters
    ----------
    vertices_at : callable
        ``vertices_at(percent) -> sequence of (H, G)`` (or objects with ``.H``,
        ``.G``), e.g. ``lambda p: polytope_vertices(plane, p)``.  A ValueError
        (model undefined at that p, e.g. an added mass changing sign at
        p >= 100 %) counts as infeasible, with an :class:`UncertaintyCapWarning`.
    nominal : (H, G), optional
        G_0 of the structured gain; default ``vertices_at(0)[0]``.
    variant, backend, solver
        As in :func:`design_robust_gain`.
    upper, step, tol : float
        Search bound, scan step and bisection tolerance [%].

    Returns
    -------
    float or None
        The margin [%] (the feasible end of the final bracket); ``upper`` with
        an :class:`UncertaintyCapWarning` if still feasible there; None if
        infeasible already at 0 %.
    """
    if nominal is None:
        nominal = as_pair(list(vertices_at(0.0))[0])

    def test(p: float) -> bool:
        return is_quadratically_stabilizable(vertices_at(p), nominal, variant=variant, backend=backend,
                                             solver=solver)

    return _largest_passing(test, upper, step, tol, "max_feasible_uncertainty")


def paper_gain_max_uncertainty(K, vertices_at: Callable[[float], Sequence], *, upper: float = 100.0,
                               step: float = 1.0, tol: float = 0.01) -> float | None:
    """Largest uncertainty p [%] for which u = -K x keeps every vertex Hurwitz.

    Vertex-wise eigenvalue test (necessary for the polytope, not sufficient).

    Parameters
    ----------
    K : array_like, shape (n,)
    vertices_at : callable
        As in :func:`max_feasible_uncertainty`.
    upper, step, tol : float
        Search bound, scan step and bisection tolerance [%].

    Returns
    -------
    float or None
        The margin [%]; None if the gain does not stabilise the vertices even
        at 0 % (the nominal model).
    """
    def test(p: float) -> bool:
        pairs = as_pairs(vertices_at(p))
        gain = flat_gain(K, pairs[0][0].shape[0]).reshape(1, -1)
        return all(np.linalg.eigvals(H - G @ gain).real.max() < 0.0 for H, G in pairs)

    return _largest_passing(test, upper, step, tol, "paper_gain_max_uncertainty")
