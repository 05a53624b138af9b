r"""Robust state-feedback synthesis of Section 4 (Theorems 3-4), made well-posed.

The paper (Vadapalli & Mahapatra 2023, Section 4, eqs. 37-62) designs, for
each plane, a single-input state feedback

.. math:: u = -K x, \qquad K = R^{-1} G_0^T P                        \tag{40, 53}

for the polytope :math:`\dot x = H(\gamma) x + G(\gamma) u`,
:math:`(H, G)(\gamma) = \sum_i \gamma_i (H_i, G_i)` (eq. 48), such that
:math:`V(x) = x^T P x` is a common Lyapunov function of every closed loop
:math:`H_i - G_i K`.  As printed the conditions are not usable (see
:data:`PAPER_CORRECTIONS`, which is the list of what we changed and why):

* eqs. (39)/(52) have the inequality sign reversed: with the derivative
  (45)/(58), :math:`\dot V < 0` needs
  :math:`H^T P + P H - P G (R^{-T} + R^{-1}) G^T P < 0`; the paper's own
  printed P satisfies the reversed sign (its matrix is positive definite);
* (52)/(53) use the unknown :math:`G(\gamma)` in the gain, which is not
  implementable; the printed K equals :math:`R^{-1} G_0^T P` with the
  *nominal* :math:`G_0 = G_T` (checked to 1e-3 in the tests), so the closed
  loop at vertex i is :math:`H_i - G_i R^{-1} G_0^T P`;
* (61)/(62) is neither symmetric nor linear in P.

Structured variant (the paper's gain structure, convex)
-------------------------------------------------------
With :math:`X = P^{-1} \succ 0` and :math:`\rho = R^{-1} > 0` (scalar, single
input) the congruence :math:`X (\cdot) X` of the corrected vertex condition

.. math:: (H_i - \rho G_i G_0^T P)^T P + P (H_i - \rho G_i G_0^T P) \prec 0

is linear in :math:`(X, \rho)`:

.. math:: H_i X + X H_i^T - \rho (G_i G_0^T + G_0 G_i^T) \prec 0 .     \tag{S}

Being affine in :math:`(H_i, G_i)`, (S) at the vertices implies it on the
whole polytope.  Feasibility alone is homogeneous in :math:`(X, \rho)` and does
not fix a design, so we add the cost of the optimal variant below while
keeping :math:`Y = K X = \rho G_0^T`: the result is the best guaranteed cost
achievable *with the paper's gain structure*, and its (1,1) block is exactly
(S) plus :math:`X Q X + \rho^2 G_0 R G_0^T \succeq 0`, so (S) holds strictly.

Optimal variant (guaranteed-cost robust LQR)
--------------------------------------------
For weights :math:`Q \succ 0, R \succ 0` and the cost
:math:`J = \int_0^\infty x^T Q x + u^T R u \, dt`, a common :math:`P` with

.. math:: (H_i - G_i K)^T P + P (H_i - G_i K) + Q + K^T R K \preceq 0 \quad \forall i

gives :math:`\dot V \le -(x^T Q x + u^T R u)` on the polytope, hence
:math:`J \le x_0^T P x_0` and, for :math:`E[x_0 x_0^T] = I`,
:math:`E J \le \operatorname{tr} P`.  With :math:`X = P^{-1}`, :math:`Y = K X`
and a congruence by X, then a Schur complement, each vertex condition is the LMI

.. math::
   M_i = \begin{pmatrix}
     H_i X + X H_i^T - G_i Y - Y^T G_i^T & X Q^{1/2} & Y^T R^{1/2} \\
     Q^{1/2} X & -I & 0 \\
     R^{1/2} Y & 0 & -I \end{pmatrix} \preceq -\epsilon I ,

and we minimise :math:`\operatorname{tr} Z` subject to
:math:`\begin{pmatrix} Z & I \\ I & X \end{pmatrix} \succeq 0`
(:math:`Z \succeq X^{-1} = P`) and :math:`X \succeq \epsilon I`.  The objective
is strictly convex in X, so the design is unique and does not depend on the
solver.  With a single vertex the optimum is the Riccati solution:
:math:`P = P_{\mathrm{ARE}}`, :math:`K = R^{-1} G^T P_{\mathrm{ARE}}` (tested
against :func:`scipy.linalg.solve_continuous_are`).  Because
:math:`Q + K^T R K \succ 0`, every returned P also certifies
:math:`(H_i - G_i K)^T P + P (H_i - G_i K) \prec 0` with room to spare.
Feasibility of this LMI does not depend on Q, R (scale :math:`(X, Y) \to t(X, Y)`,
:math:`t \to 0`): it is exactly quadratic stabilisability of the polytope,
which is what :func:`max_feasible_uncertainty` measures.

Two stacks
----------
``backend="drake"`` builds a :class:`pydrake.solvers.MathematicalProgram`
directly from numeric LMI coefficient matrices
(``AddLinearMatrixInequalityConstraint(F, vars)``, no symbolic parsing) and
solves it with Clarabel (default), SCS or CSDP.  ``backend="cvxpy"`` writes the
same problem in cvxpy's modelling language and solves it with Clarabel (or
SCS).  Neither status string is trusted: every design returned carries a
:class:`Certificate` recomputed from (K, P) after the solve, and the LMI
residuals are re-evaluated at the returned point.

Units: states are the plane's (w [m/s], q [rad/s], theta [rad]) or
(v [m/s], r [rad/s]); the input is the fin angle [rad]; K is in rad per state
unit.

This module holds :func:`design_robust_gain` and re-exports :mod:`~aurv_drake.design.lmi`,
:mod:`~aurv_drake.design.synthesis_backends`, :mod:`~aurv_drake.design.audit` and
:mod:`~aurv_drake.design.margins`.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass

import numpy as np

from aurv_drake.design.audit import audit_printed_design, cascade_stable_yaw_gain_range, guaranteed_cost_violation
from aurv_drake.design.lmi import (
    HORIZONTAL_WEIGHTS,
    VERTICAL_WEIGHTS,
    Certificate,
    CertificateError,
    DesignWeights,
    InfeasibleDesignError,
    UncertaintyCapWarning,
    psd_blocks,
    certify,
    default_weights,
)
from aurv_drake.design.margins import is_quadratically_stabilizable, max_feasible_uncertainty, paper_gain_max_uncertainty
from aurv_drake.design.synthesis_backends import (
    make_problem,
    solve_cvxpy,
    solve_drake,
    stabilize,
    design_program,
)

__all__ = [
    "PAPER_CORRECTIONS",
    "InfeasibleDesignError",
    "CertificateError",
    "UncertaintyCapWarning",
    "DesignWeights",
    "VERTICAL_WEIGHTS",
    "HORIZONTAL_WEIGHTS",
    "default_weights",
    "Certificate",
    "RobustDesign",
    "certify",
    "design_robust_gain",
    "design_program",
    "audit_printed_design",
    "guaranteed_cost_violation",
    "cascade_stable_yaw_gain_range",
    "is_quadratically_stabilizable",
    "max_feasible_uncertainty",
    "paper_gain_max_uncertainty",
]


#: Corrections to Section 4 of the paper, as data (feeds the report's
#: assumptions table).  Each entry: the item, what the paper prints, what we
#: do instead, and why.
PAPER_CORRECTIONS: tuple[dict[str, str], ...] = (
    {
        "item": "Sign of the Lyapunov inequality, eqs. (39) and (52)",
        "paper": "−Hᵀ P − P H + P G (R⁻ᵀ + R⁻¹) Gᵀ P ≤ 0, P ≥ 0",
        "ours": "H_iᵀ P + P H_i − P (G_i R⁻¹ G_0ᵀ + G_0 R⁻¹ G_iᵀ) P ≤ −ε I, P ≥ ε I",
        "reason": "By (45)/(58) V̇ = −xᵀ[P G (R⁻ᵀ + R⁻¹) Gᵀ P − Hᵀ P − P H] x, so V̇ < 0 needs "
                  "the bracket positive definite, i.e. the printed matrix ≥ 0, not ≤ 0. The paper's own "
                  "printed P satisfies the reversed sign (the printed matrix is positive definite at "
                  "every vertex).",
    },
    {
        "item": "Input matrix in the gain, eqs. (52)-(53)",
        "paper": "K_TR = R⁻¹ G_TR(γ)ᵀ P, condition quadratic in G_TR(γ)",
        "ours": "K = R⁻¹ G_0ᵀ P with the nominal G_0 = G_T; vertex closed loop H_i − G_i K",
        "reason": "γ is unknown, so a gain depending on G(γ) is not implementable; the printed K "
                  "of both planes equals R⁻¹ G_Tᵀ P with the nominal G_T (to 1e-3). With G_0 fixed the "
                  "condition is affine in (H_i, G_i), so the vertex conditions imply it on the whole "
                  "polytope; the printed form, concave in G(γ), does not have that property.",
    },
    {
        "item": "LMI form, eqs. (61)-(62)",
        "paper": "[[−Hᵀ P − P H, −P G], [Gᵀ P, Y]] ≤ 0 with Y = (R⁻ᵀ + R⁻¹)⁻¹",
        "ours": "X = P⁻¹, ρ = R⁻¹: H_i X + X H_iᵀ − ρ (G_i G_0ᵀ + G_0 G_iᵀ) ≤ −ε I "
                "(structured); Schur-complement guaranteed-cost LMI in (X, Y = K X) (optimal)",
        "reason": "The printed block matrix is not symmetric (off-diagonal blocks −P G and Gᵀ P), and "
                  "P G Y⁻¹ Gᵀ P is quadratic in P, so it is not an LMI in P; the change of variables "
                  "X = P⁻¹ makes the conditions linear.",
    },
    {
        "item": "Strictness",
        "paper": "P ≥ 0 and ≤ 0 (non-strict)",
        "ours": "X ≥ ε I and vertex LMIs ≤ −ε I with explicit ε (default 1e-6)",
        "reason": "Asymptotic stability needs strict inequalities; a semidefinite program only enforces "
                  "non-strict ones, hence explicit margins.",
    },
    {
        "item": "Dimensions in Theorems 3-4 and Lemmas 1-2",
        "paper": "R ∈ ℝⁿˣⁿ, K_T ∈ ℝⁿˣⁿ",
        "ours": "R ∈ ℝ¹ˣ¹, K ∈ ℝ¹ˣⁿ (one fin per plane)",
        "reason": "u is the scalar fin angle, G_T is n × 1; R must be m × m and K m × n with m = 1.",
    },
    {
        "item": "'Necessary and sufficient' in Theorems 3-4",
        "paper": "necessary and sufficient conditions",
        "ours": "sufficient conditions",
        "reason": "A common quadratic Lyapunov function is only sufficient for stability of a polytope; "
                  "the paper's own proof ends with 'sufficient condition'.",
    },
    {
        "item": "Optimality and uniqueness of the design",
        "paper": "Q printed, but Q enters no condition of Section 4; (52) is a feasibility problem "
                 "solved with YALMIP",
        "ours": "guaranteed-cost robust LQR: minimise tr Z, [[Z, I], [I, X]] ≥ 0, with stated Q, R",
        "reason": "A feasibility LMI has a set of solutions, so the printed P, R depend on the solver; a "
                  "strictly convex objective makes the design unique and solver independent, and with "
                  "one vertex it reduces to the Riccati LQR.",
    },
    {
        "item": "Horizontal-plane weights",
        "paper": "Q = 119.9299 I, R = 1.5146e-10 (R/Q ≈ 1.3e-12)",
        "ours": "Bryson's rule: Q = diag(1/0.5², 1/0.5²), R = 1/0.4²",
        "reason": "With the printed ratio the LQR gain is ≈ 7e5 rad per m/s, absurd for a rudder that "
                  "saturates near 0.4 rad; Bryson's rule scales states of order 0.5 and the rudder "
                  "limit 0.4 rad to unit cost.",
    },
)


# ---------------------------------------------------------------- result


@dataclass(frozen=True, eq=False)
class RobustDesign:
    """A certified robust gain u = -K x.

    Attributes
    ----------
    K : ndarray, shape (n,)
        Gain [rad per state unit].
    P : ndarray, shape (n, n)
        Common Lyapunov matrix, P = X^-1.
    certificate : Certificate
        Checked numerically after the solve (always valid for a returned design).
    variant : str
        ``"optimal"`` or ``"structured"``.
    backend, solver : str
        Stack that produced it.
    seconds : float
        Wall time of building and solving the program [s] (module imports
        excluded; the certificate check is not included).
    cost_bound : float
        tr Z >= tr P, the bound on E[J] for E[x0 x0^T] = I.
    solver_status : str
        The solver's status string.
    gain_scale : float or None
        rho = R^-1 of the structured variant (K = rho G_0^T P); None for ``"optimal"``.
    weights : DesignWeights
    margin : float
    """

    K: np.ndarray
    P: np.ndarray
    certificate: Certificate
    variant: str
    backend: str
    solver: str
    seconds: float
    cost_bound: float
    solver_status: str
    gain_scale: float | None
    weights: DesignWeights
    margin: float

    def to_dict(self) -> dict:
        """JSON-ready ``{"K", "P", "solver", "seconds", "certificate"}``."""
        return {
            "K": [float(k) for k in self.K],
            "P": [[float(p) for p in row] for row in self.P],
            "solver": self.solver,
            "seconds": float(self.seconds),
            "certificate": self.certificate.to_dict(),
        }


# ---------------------------------------------------------------- design


def design_robust_gain(vertices, nominal=None, *, weights: DesignWeights | None = None,
                       variant: str = "optimal", backend: str = "drake", solver: str = "clarabel",
                       margin: float = 1e-6, residual_tolerance: float | None = None) -> RobustDesign:
    r"""Certified robust state feedback u = -K x for a polytope of (H, G).

    Solves the guaranteed-cost LMI of the module docstring: minimise tr Z
    subject to, for every vertex i, :math:`M_i(X, Y) \preceq -\epsilon I`,
    :math:`X \succeq \epsilon I` and :math:`[[Z, I], [I, X]] \succeq 0`; then
    :math:`P = X^{-1}`, :math:`K = Y P`.

    Parameters
    ----------
    vertices : sequence of (H, G)
        Polytope vertices; G of shape (n,) or (n, 1).  Objects with ``.H`` and
        ``.G`` (e.g. ``aurv_drake.design.linearization.Vertex``) are accepted.
    nominal : (H, G), optional
        Nominal model; its G is the G_0 of the structured gain
        K = rho G_0^T P.  Default: the vertex average.
    weights : DesignWeights, optional
        Default Q = I, R = 1 (use :func:`default_weights` for a plane).
    variant : {"optimal", "structured"}
        ``"optimal"``: Y = K X free (guaranteed-cost robust LQR).
        ``"structured"``: Y = rho G_0^T, i.e. the paper's K = R^-1 G_0^T P
        with R = 1/rho a decision variable.
    backend : {"drake", "cvxpy"}
    solver : {"clarabel", "scs", "csdp"}
        ``"csdp"`` only with ``backend="drake"``.  SCS (first order, run to
        1e-6) is slow on these problems: about 3 s through cvxpy and tens of
        seconds through Drake for four vertices; use it for cross-checks.
    margin : float
        epsilon > 0 of the strict inequalities.
    residual_tolerance : float, optional
        Largest accepted violation of the LMIs re-evaluated at the returned
        point (relative to max(1, block norm)); default 1e-6 (Clarabel,
        CSDP), 1e-5 (SCS).

    Returns
    -------
    RobustDesign
        With a valid :class:`Certificate`.

    Raises
    ------
    InfeasibleDesignError
        If the solver does not report an accurate solution.  The normalised
        stabilisation LMI (see :func:`is_quadratically_stabilizable`) is then
        solved to tell the cases apart: if it is infeasible, ``status`` is its
        solver status (e.g. ``"PrimalInfeasible (kInfeasibleConstraints)"``,
        ``"infeasible"``); otherwise ``status`` is the guaranteed-cost solve's
        own (e.g. ``"AlmostSolved"``: an inaccurate solve, typically because
        the cost bound is huge near the edge of stabilisability).
    CertificateError
        (a subclass) If the solver reports success but the LMI residuals or
        the certificate fail their numerical check.
    ValueError
        On malformed input.

    Examples
    --------
    >>> import numpy as np
    >>> H, G = np.array([[0.1, 1.0], [0.0, -1.0]]), np.array([0.0, 1.0])
    >>> design = design_robust_gain([(H, G)])
    >>> design.certificate.valid
    True
    """
    problem = make_problem(vertices, nominal, weights, variant, backend, solver, margin)
    weights = problem.weights
    n = problem.n
    G0 = problem.G0
    importlib.import_module("pydrake.solvers" if backend == "drake" else "cvxpy")  # not timed
    start = time.perf_counter()
    solve = solve_drake if backend == "drake" else solve_cvxpy
    X, Y, Z, status, ok = solve(problem, solver)
    seconds = time.perf_counter() - start
    if not ok:
        # Interior-point solvers often report a numerical error rather than
        # infeasibility here (X -> 0 is almost feasible for tiny margins); the
        # normalised stabilisation LMI tells the two cases apart.
        _, _, feasibility_status, feasible = stabilize(problem, backend, solver)
        if not feasible:
            raise InfeasibleDesignError(
                "robust LMI infeasible: no common quadratic Lyapunov function for the vertex set"
                + (" with the gain structure K = rho G_0^T P" if variant == "structured" else "")
                + f" (guaranteed-cost solve: {status})", status=feasibility_status, backend=backend,
                solver=solver)
        raise InfeasibleDesignError(
            "inaccurate solve of the guaranteed-cost LMI although the vertex set is quadratically "
            "stabilisable", status=status, backend=backend, solver=solver)
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y)) and np.all(np.isfinite(Z))):
        raise CertificateError("solver returned non-finite values", status=status, backend=backend,
                               solver=solver)
    # Residuals of every constraint at the returned point (never trust the status).
    tolerance = residual_tolerance if residual_tolerance is not None else (1e-5 if solver == "scs" else 1e-6)
    for block in psd_blocks(problem, X, Y, Z, constant=True):
        sym = 0.5 * (block + block.T)
        worst = float(np.linalg.eigvalsh(sym).min())
        if worst < -tolerance * max(1.0, float(np.linalg.norm(sym, 2))):
            raise CertificateError(f"LMI residual {worst:.3e} at the returned point", status=status,
                                   backend=backend, solver=solver)
    P = np.linalg.inv(X)
    P = 0.5 * (P + P.T)
    K = (Y @ P).reshape(n)
    certificate = certify(K, P, problem.pairs)
    if not certificate.valid:
        raise CertificateError(f"certificate check failed: {certificate.to_dict()}", status=status,
                               backend=backend, solver=solver)
    gain_scale = None
    if variant == "structured":
        gain_scale = float(Y[0] @ G0[:, 0] / float(G0[:, 0] @ G0[:, 0]))
    return RobustDesign(K=K, P=P, certificate=certificate, variant=variant, backend=backend,
                        solver=solver, seconds=seconds, cost_bound=float(np.trace(Z)),
                        solver_status=status, gain_scale=gain_scale, weights=weights,
                        margin=float(margin))
