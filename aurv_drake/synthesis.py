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
"""

from __future__ import annotations

import functools
import importlib
import math
import time
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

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
    "DesignProgram",
    "design_program",
    "audit_printed_design",
    "guaranteed_cost_violation",
    "cascade_stable_yaw_gain_range",
    "is_quadratically_stabilizable",
    "max_feasible_uncertainty",
    "paper_gain_max_uncertainty",
    "synthesis_section",
]

#: Corrections to Section 4 of the paper, as data (feeds the report's
#: assumptions table).  Each entry: the item, what the paper prints, what we
#: do instead, and why.
PAPER_CORRECTIONS: tuple[dict[str, str], ...] = (
    {
        "item": "Sign of the Lyapunov inequality, eqs. (39) and (52)",
        "paper": "-H^T P - P H + P G (R^-T + R^-1) G^T P <= 0, P >= 0",
        "ours": "H_i^T P + P H_i - P (G_i R^-1 G_0^T + G_0 R^-1 G_i^T) P <= -eps I, P >= eps I",
        "reason": "By (45)/(58) V_dot = -x^T[P G (R^-T+R^-1) G^T P - H^T P - P H] x, so V_dot < 0 needs "
                  "the bracket positive definite, i.e. the printed matrix >= 0, not <= 0. The paper's own "
                  "printed P satisfies the reversed sign (the printed matrix is positive definite at "
                  "every vertex).",
    },
    {
        "item": "Input matrix in the gain, eqs. (52)-(53)",
        "paper": "K_TR = R^-1 G_TR(gamma)^T P, condition quadratic in G_TR(gamma)",
        "ours": "K = R^-1 G_0^T P with the nominal G_0 = G_T; vertex closed loop H_i - G_i K",
        "reason": "gamma is unknown, so a gain depending on G(gamma) is not implementable; the printed K "
                  "of both planes equals R^-1 G_T^T P with the nominal G_T (to 1e-3). With G_0 fixed the "
                  "condition is affine in (H_i, G_i), so the vertex conditions imply it on the whole "
                  "polytope; the printed form, concave in G(gamma), does not have that property.",
    },
    {
        "item": "LMI form, eqs. (61)-(62)",
        "paper": "[[-H^T P - P H, -P G], [G^T P, Y]] <= 0 with Y = (R^-T + R^-1)^-1",
        "ours": "X = P^-1, rho = R^-1: H_i X + X H_i^T - rho (G_i G_0^T + G_0 G_i^T) <= -eps I "
                "(structured); Schur-complement guaranteed-cost LMI in (X, Y = K X) (optimal)",
        "reason": "The printed block matrix is not symmetric (off-diagonal blocks -P G and G^T P), and "
                  "P G Y^-1 G^T P is quadratic in P, so it is not an LMI in P; the change of variables "
                  "X = P^-1 makes the conditions linear.",
    },
    {
        "item": "Strictness",
        "paper": "P >= 0 and <= 0 (non-strict)",
        "ours": "X >= eps I and vertex LMIs <= -eps I with explicit eps (default 1e-6)",
        "reason": "Asymptotic stability needs strict inequalities; a semidefinite program only enforces "
                  "non-strict ones, hence explicit margins.",
    },
    {
        "item": "Dimensions in Theorems 3-4 and Lemmas 1-2",
        "paper": "R in R^{n x n}, K_T in R^{n x n}",
        "ours": "R in R^{1 x 1}, K in R^{1 x n} (one fin per plane)",
        "reason": "u is the scalar fin angle, G_T is n x 1; R must be m x m and K m x n with m = 1.",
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
        "ours": "guaranteed-cost robust LQR: minimise tr Z, [[Z, I], [I, X]] >= 0, with stated Q, R",
        "reason": "A feasibility LMI has a set of solutions, so the printed P, R depend on the solver; a "
                  "strictly convex objective makes the design unique and solver independent, and with "
                  "one vertex it reduces to the Riccati LQR.",
    },
    {
        "item": "Horizontal-plane weights",
        "paper": "Q = 119.9299 I, R = 1.5146e-10 (R/Q ~ 1.3e-12)",
        "ours": "Bryson's rule: Q = diag(1/0.5^2, 1/0.5^2), R = 1/0.4^2",
        "reason": "With the printed ratio the LQR gain is ~7e5 rad per m/s, absurd for a rudder that "
                  "saturates near 0.4 rad; Bryson's rule scales states of order 0.5 and the rudder "
                  "limit 0.4 rad to unit cost.",
    },
)


class InfeasibleDesignError(RuntimeError):
    """No certified gain: the LMI is infeasible or the solve is not trustworthy.

    Attributes
    ----------
    status : str
        The solver's own status (e.g. ``"PrimalInfeasible"``, ``"infeasible"``)
        or a description of the failed numerical check.
    backend : str
        ``"drake"`` or ``"cvxpy"``.
    solver : str
        Solver name (``"clarabel"``, ``"scs"``, ``"csdp"``).
    """

    def __init__(self, message: str, *, status: str, backend: str = "", solver: str = ""):
        super().__init__(f"{message} [backend={backend}, solver={solver}, status={status}]")
        self.status = status
        self.backend = backend
        self.solver = solver


class CertificateError(InfeasibleDesignError):
    """The solver reported success but the numerical check of the result failed."""


class UncertaintyCapWarning(UserWarning):
    """A margin search hit its upper bound (or the model's domain) while still feasible."""


# ---------------------------------------------------------------------------
# Weights
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class DesignWeights:
    """State and input weights of the guaranteed-cost design, J = ∫ xᵀQx + uᵀRu dt.

    Parameters
    ----------
    state : tuple of float
        Diagonal of Q, one entry per state, in 1/(state unit)^2.
    input : float
        R, in 1/rad^2 (fin angle).
    rationale : str
        Why these numbers.
    """

    state: tuple[float, ...]
    input: float
    rationale: str = ""

    def __post_init__(self):
        state = tuple(float(q) for q in self.state)
        object.__setattr__(self, "state", state)
        object.__setattr__(self, "input", float(self.input))
        if not state or not all(math.isfinite(q) and q > 0 for q in state):
            raise ValueError(f"DesignWeights.state must be positive finite numbers, got {self.state!r}")
        if not (math.isfinite(self.input) and self.input > 0):
            raise ValueError(f"DesignWeights.input must be a positive finite number, got {self.input!r}")

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 (control notation)
        """Q as an (n, n) array."""
        return np.diag(self.state)

    @property
    def R(self) -> np.ndarray:  # noqa: N802 (control notation)
        """R as a (1, 1) array."""
        return np.array([[self.input]])


#: Vertical plane: the paper's printed ratio R/Q = 8.3455e3 / 4.3974e3 (only
#: the ratio matters for the gain), i.e. Q = I, R = 1.8978.  It is close to
#: Bryson's rule with |w|, |q|, |theta| ~ 0.5 and the 0.4 rad stern-plane limit
#: (R/Q = 1.5625) and gives |K| ~ 0.5 rad per unit state.
VERTICAL_WEIGHTS = DesignWeights(
    state=(1.0, 1.0, 1.0),
    input=8.3455e3 / 4.3974e3,
    rationale="paper's printed R/Q ratio (8.3455e3 / 4.3974e3); close to Bryson's rule "
              "(states ~0.5, stern plane 0.4 rad)",
)
#: Horizontal plane: the printed R/Q ~ 1.3e-12 would give gains ~1e6; Bryson's
#: rule with |v| ~ 0.5 m/s, |r| ~ 0.5 rad/s and the 0.4 rad rudder limit.
HORIZONTAL_WEIGHTS = DesignWeights(
    state=(1.0 / 0.5**2, 1.0 / 0.5**2),
    input=1.0 / 0.4**2,
    rationale="Bryson's rule: v, r ~ 0.5 (m/s, rad/s), rudder limit 0.4 rad; the printed "
              "R/Q ~ 1.3e-12 would give gains ~1e6",
)


def default_weights(plane: str) -> DesignWeights:
    """Default :class:`DesignWeights` of a plane (``"vertical"`` or ``"horizontal"``)."""
    try:
        return {"vertical": VERTICAL_WEIGHTS, "horizontal": HORIZONTAL_WEIGHTS}[plane]
    except KeyError:
        raise ValueError(f"plane must be 'vertical' or 'horizontal', got {plane!r}") from None


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Certificate:
    """Numerical check of a design, recomputed from (K, P) after the solve.

    Attributes
    ----------
    P_min_eig : float
        Smallest eigenvalue of P (must be > 0).
    lyapunov_max_eig : tuple of float
        Per vertex, largest eigenvalue of (H_i - G_i K)^T P + P (H_i - G_i K) (must be < 0).
    closed_loop_max_real : tuple of float
        Per vertex, largest real part of the eigenvalues of H_i - G_i K [1/s] (must be < 0).
    """

    P_min_eig: float
    lyapunov_max_eig: tuple[float, ...]
    closed_loop_max_real: tuple[float, ...]

    @property
    def valid(self) -> bool:
        """True if P > 0, every vertex Lyapunov matrix < 0 and every closed loop is Hurwitz."""
        return (self.P_min_eig > 0.0 and all(v < 0.0 for v in self.lyapunov_max_eig)
                and all(v < 0.0 for v in self.closed_loop_max_real))

    def to_dict(self) -> dict:
        """JSON-ready dict ``{"P_min_eig", "lyapunov_max_eig", "closed_loop_max_real"}``."""
        return {
            "P_min_eig": float(self.P_min_eig),
            "lyapunov_max_eig": [float(v) for v in self.lyapunov_max_eig],
            "closed_loop_max_real": [float(v) for v in self.closed_loop_max_real],
        }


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


# ---------------------------------------------------------------------------
# Input normalisation
# ---------------------------------------------------------------------------


def _as_pair(vertex) -> tuple[np.ndarray, np.ndarray]:
    """(H, G) from a pair or from an object with ``.H`` and ``.G``; G as (n, 1)."""
    if hasattr(vertex, "H") and hasattr(vertex, "G"):
        H, G = vertex.H, vertex.G
    elif isinstance(vertex, Mapping):
        H, G = vertex["H"], vertex["G"]
    else:
        H, G = vertex
    H = np.asarray(H, dtype=float)
    G = np.asarray(G, dtype=float)
    n = H.shape[0] if H.ndim == 2 else -1
    if H.ndim != 2 or H.shape != (n, n):
        raise ValueError(f"H must be a square matrix, got shape {H.shape}")
    if G.shape == (n,):
        G = G.reshape(n, 1)
    if G.shape != (n, 1):
        raise ValueError(f"G must have shape ({n},) or ({n}, 1) (single input), got {G.shape}")
    if not (np.all(np.isfinite(H)) and np.all(np.isfinite(G))):
        raise ValueError("H and G must be finite")
    return H, G


def _as_pairs(vertices) -> list[tuple[np.ndarray, np.ndarray]]:
    pairs = [_as_pair(v) for v in vertices]
    if not pairs:
        raise ValueError("at least one vertex is required")
    n = pairs[0][0].shape[0]
    if any(H.shape[0] != n for H, _ in pairs):
        raise ValueError("all vertices must have the same state dimension")
    return pairs


def _flat_gain(K, n: int) -> np.ndarray:
    K = np.asarray(K, dtype=float).reshape(-1)
    if K.shape != (n,):
        raise ValueError(f"K must have {n} entries (single input), got shape {np.shape(K)}")
    return K


# ---------------------------------------------------------------------------
# Certificate
# ---------------------------------------------------------------------------


def certify(K, P, vertices) -> Certificate:
    """Numerical certificate of u = -K x with Lyapunov matrix P on the vertices.

    Parameters
    ----------
    K : array_like, shape (n,) or (1, n)
    P : array_like, shape (n, n)
        Symmetrised before use.
    vertices : sequence of (H, G)
        G of shape (n,) or (n, 1); objects with ``.H`` and ``.G`` are accepted.

    Returns
    -------
    Certificate
        Eigenvalues only; no solver output is used.
    """
    pairs = _as_pairs(vertices)
    n = pairs[0][0].shape[0]
    K = _flat_gain(K, n).reshape(1, n)
    P = np.asarray(P, dtype=float)
    P = 0.5 * (P + P.T)
    lyapunov, real = [], []
    for H, G in pairs:
        closed = H - G @ K
        lyapunov.append(float(np.linalg.eigvalsh(closed.T @ P + P @ closed).max()))
        real.append(float(np.linalg.eigvals(closed).real.max()))
    return Certificate(P_min_eig=float(np.linalg.eigvalsh(P).min()),
                       lyapunov_max_eig=tuple(lyapunov), closed_loop_max_real=tuple(real))


# ---------------------------------------------------------------------------
# The LMIs, once, as numeric affine maps
# ---------------------------------------------------------------------------


@dataclass
class _Problem:
    """Data of one design LMI: vertices, nominal G_0, weights and margin."""

    pairs: list
    G0: np.ndarray
    Q_half: np.ndarray
    R_half: np.ndarray
    margin: float
    variant: str
    weights: DesignWeights

    @property
    def n(self) -> int:
        return self.pairs[0][0].shape[0]


@functools.lru_cache(maxsize=None)
def _sym_basis(n: int) -> np.ndarray:
    """Basis S_ab (a <= b) of symmetric n x n matrices (E_ab + E_ba, or E_aa), shape (n(n+1)/2, n, n)."""
    rows, cols = np.triu_indices(n)
    basis = np.zeros((rows.size, n, n))
    basis[np.arange(rows.size), rows, cols] = 1.0
    basis[np.arange(rows.size), cols, rows] = 1.0
    basis.setflags(write=False)
    return basis


def _psd_blocks(problem: _Problem, X, Y, Z, constant: bool) -> list[np.ndarray]:
    """The program's constraints as matrices that must be PSD, at (X, Y, Z).

    Affine in (X, Y, Z); ``constant`` adds the constant terms (margins,
    identities).  Used to build Drake's LMI coefficients and to re-evaluate
    residuals at a solution.
    """
    n = problem.n
    c = 1.0 if constant else 0.0
    eye = np.eye(n)
    blocks = [X - c * problem.margin * eye]
    Qh, Rh = problem.Q_half, problem.R_half
    size = 2 * n + 1
    for H, G in problem.pairs:
        top = H @ X + X @ H.T - G @ Y - Y.T @ G.T
        M = np.zeros((size, size))
        M[:n, :n] = top
        M[:n, n:2 * n] = X @ Qh
        M[n:2 * n, :n] = Qh @ X
        M[:n, 2 * n:] = Y.T @ Rh
        M[2 * n:, :n] = Rh @ Y
        M[n:, n:] -= c * np.eye(n + 1)
        blocks.append(-M - c * problem.margin * np.eye(size))
    gram = np.zeros((2 * n, 2 * n))
    gram[:n, :n] = Z
    gram[n:, n:] = X
    gram[:n, n:] = gram[n:, :n] = c * eye
    blocks.append(gram)
    return blocks


def _unpack(problem: _Problem, z: np.ndarray):
    """(X, Y, Z) from the Drake decision vector z = [x, y or rho, z]."""
    n = problem.n
    basis = _sym_basis(n)
    ns = basis.shape[0]
    z = np.asarray(z, dtype=float)
    X = np.tensordot(z[:ns], basis, axes=1)
    if problem.variant == "optimal":
        Y = z[ns:ns + n].reshape(1, n)
        offset = ns + n
    else:
        Y = z[ns] * problem.G0.T
        offset = ns + 1
    Z = np.tensordot(z[offset:offset + ns], basis, axes=1)
    return X, Y, Z


def _num_vars(problem: _Problem) -> int:
    n = problem.n
    ns = n * (n + 1) // 2
    return 2 * ns + (n if problem.variant == "optimal" else 1)


def _drake_lmi_coefficients(problem: _Problem) -> list[list[np.ndarray]]:
    """For each PSD block of :func:`_psd_blocks`, [F0, F1, ...] with block(z) = F0 + sum_k z_k F_k.

    Written out per variable group (vectorised over the basis) rather than by
    evaluating the blocks N + 1 times; ``tests`` check it against
    :func:`_psd_blocks`.
    """
    n = problem.n
    basis = _sym_basis(n)
    ns = basis.shape[0]
    if problem.variant == "optimal":
        y_basis = np.eye(n).reshape(n, 1, n)  # Y = e_j^T
    else:
        y_basis = problem.G0.T.reshape(1, 1, n)  # Y = rho G_0^T
    ny = y_basis.shape[0]
    N = 2 * ns + ny
    size = 2 * n + 1
    constants = _psd_blocks(problem, np.zeros((n, n)), np.zeros((1, n)), np.zeros((n, n)), constant=True)

    x_block = np.zeros((N, n, n))
    x_block[:ns] = basis
    coefficients = [[constants[0], *x_block]]
    Qh, Rh = problem.Q_half, problem.R_half
    for H, G in problem.pairs:
        F = np.zeros((N, size, size))
        # X part: -[[H S + S H^T, S Qh, 0], [Qh S, 0, 0], [0, 0, 0]].
        HS = H @ basis  # (ns, n, n)
        F[:ns, :n, :n] = -(HS + HS.transpose(0, 2, 1))
        F[:ns, :n, n:2 * n] = -(basis @ Qh)
        F[:ns, n:2 * n, :n] = -(Qh @ basis)
        # Y part: -[[-(G Y + Y^T G^T), 0, Y^T Rh], [0, 0, 0], [Rh Y, 0, 0]].
        GY = G @ y_basis  # (ny, n, n)
        F[ns:ns + ny, :n, :n] = GY + GY.transpose(0, 2, 1)
        F[ns:ns + ny, :n, 2 * n:] = -(y_basis.transpose(0, 2, 1) @ Rh)
        F[ns:ns + ny, 2 * n:, :n] = -(Rh @ y_basis)
        coefficients.append([constants[len(coefficients)], *F])
    gram = np.zeros((N, 2 * n, 2 * n))
    gram[:ns, n:, n:] = basis
    gram[ns + ny:, :n, :n] = basis
    coefficients.append([constants[-1], *gram])
    return coefficients


# ---------------------------------------------------------------------------
# Backends
# ---------------------------------------------------------------------------

_DRAKE_SOLVERS = ("clarabel", "scs", "csdp")
_CVXPY_SOLVERS = ("clarabel", "scs")
#: SCS is first order; tighter than its defaults so the stacks can be compared.
_SCS_OPTIONS = {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 500_000}
_SCS_STATUS = {1: "solved", 2: "solved_inaccurate", -1: "unbounded", -2: "infeasible", -3: "indeterminate",
               -6: "unbounded_inaccurate", -7: "infeasible_inaccurate", -4: "sigint", -5: "failed"}
_CSDP_STATUS = {0: "success", 1: "primal_infeasible", 2: "dual_infeasible", 3: "partial_success",
                4: "max_iterations", 5: "stuck_at_edge_of_primal_feasibility",
                6: "stuck_at_edge_of_dual_feasibility", 7: "lack_of_progress", 8: "singular", 9: "nan"}


def _drake_program(coefficients: list[list[np.ndarray]], cost: np.ndarray):
    """The Drake program min cost^T z s.t. F0 + sum_k z_k F_k >= 0; return (prog, z, bindings).

    ``bindings`` are the LMI constraint bindings, one per F list and in its
    order (what :meth:`MathematicalProgramResult.GetDualSolution` takes).
    """
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(cost.size, "z")
    prog.AddLinearCost(cost, 0.0, z)
    bindings = [prog.AddLinearMatrixInequalityConstraint(F, z) for F in coefficients]
    return prog, z, bindings


def _drake_run(prog, solver: str):
    """Solve a Drake program with ``solver``; return (result, status, ok)."""
    from pydrake.solvers import ClarabelSolver, CsdpSolver, ScsSolver, SolverOptions

    options = SolverOptions()
    if solver == "clarabel":
        engine = ClarabelSolver()
    elif solver == "scs":
        engine = ScsSolver()
        for name, value in _SCS_OPTIONS.items():
            options.SetOption(ScsSolver.id(), name, value)
    else:
        engine = CsdpSolver()
    result = engine.Solve(prog, None, options)
    details = result.get_solver_details()
    if solver == "clarabel":
        status = str(details.status)
        ok = status == "Solved"
    elif solver == "scs":
        code = int(details.scs_status)
        status = _SCS_STATUS.get(code, f"scs_status={code}")
        ok = code == 1
    else:
        code = int(details.return_code)
        status = _CSDP_STATUS.get(code, f"csdp_return_code={code}")
        ok = code == 0
    if not result.is_success():
        ok = False
        status = f"{status} ({result.get_solution_result().name})"
    return result, status, ok


def _drake_solve(coefficients: list[list[np.ndarray]], cost: np.ndarray, solver: str):
    """min cost^T z s.t. F0 + sum_k z_k F_k >= 0 for each F list; return (z, status, ok)."""
    prog, z, _ = _drake_program(coefficients, cost)
    result, status, ok = _drake_run(prog, solver)
    return (np.asarray(result.GetSolution(z)) if ok else None), status, ok


def _drake_cost(problem: _Problem) -> np.ndarray:
    """Cost vector c of the Drake program: c^T z = tr Z."""
    N = _num_vars(problem)
    ns = problem.n * (problem.n + 1) // 2
    cost = np.zeros(N)
    cost[N - ns:] = _sym_basis(problem.n).trace(axis1=1, axis2=2)  # tr Z
    return cost


def _solve_drake(problem: _Problem, solver: str):
    """Guaranteed-cost LMI with Drake; return (X, Y, Z, status, ok)."""
    z, status, ok = _drake_solve(_drake_lmi_coefficients(problem), _drake_cost(problem), solver)
    if not ok:
        return None, None, None, status, False
    X, Y, Z = _unpack(problem, z)
    return X, Y, Z, status, True


def _cvxpy_variables(problem: _Problem):
    import cvxpy as cp

    n = problem.n
    X = cp.Variable((n, n), symmetric=True)
    if problem.variant == "optimal":
        Y = cp.Variable((1, n))
    else:
        Y = cp.Variable() * problem.G0.T
    return X, Y


def _cvxpy_solve(program, solver: str):
    import cvxpy as cp

    name = {"clarabel": cp.CLARABEL, "scs": cp.SCS}[solver]
    kwargs = dict(_SCS_OPTIONS) if solver == "scs" else {}
    try:
        program.solve(solver=name, **kwargs)
    except cp.error.SolverError as error:
        return f"solver_error: {error}", False
    status = str(program.status)
    return status, status == cp.OPTIMAL


def _cvxpy_program(problem: _Problem):
    """The guaranteed-cost program in cvxpy; return (program, X, Y, Z, constraints).

    ``constraints`` are in the order of :func:`_psd_blocks`: X >= eps I, one
    LMI per vertex, the Gram block [[Z, I], [I, X]] >= 0.
    """
    import cvxpy as cp

    n = problem.n
    eye = np.eye(n)
    X, Y = _cvxpy_variables(problem)
    Z = cp.Variable((n, n), symmetric=True)
    Qh, Rh, eps = problem.Q_half, problem.R_half, problem.margin
    constraints = [X >> eps * eye]
    for H, G in problem.pairs:
        top = H @ X + X @ H.T - G @ Y - Y.T @ G.T
        M = cp.bmat([
            [top, X @ Qh, Y.T @ Rh],
            [Qh @ X, -np.eye(n), np.zeros((n, 1))],
            [Rh @ Y, np.zeros((1, n)), -np.eye(1)],
        ])
        constraints.append(0.5 * (M + M.T) << -eps * np.eye(2 * n + 1))
    constraints.append(cp.bmat([[Z, eye], [eye, X]]) >> 0)
    return cp.Problem(cp.Minimize(cp.trace(Z)), constraints), X, Y, Z, constraints


def _solve_cvxpy(problem: _Problem, solver: str):
    """Same program written in cvxpy's modelling language; return (X, Y, Z, status, ok)."""
    n = problem.n
    program, X, Y, Z, _ = _cvxpy_program(problem)
    status, ok = _cvxpy_solve(program, solver)
    if not ok:
        return None, None, None, status, False
    Xv = np.asarray(X.value)
    return 0.5 * (Xv + Xv.T), np.asarray(Y.value).reshape(1, n), np.asarray(Z.value), status, True


def _stabilization_blocks(problem: _Problem, X, Y, t, constant: bool) -> list[np.ndarray]:
    """Normalised quadratic-stabilisation LMIs as PSD blocks.

    ``X - I``, ``-(H_i X + X H_i^T - G_i Y - Y^T G_i^T) - I`` and
    ``[[t, Y], [Y^T, X]]`` (t >= K X K^T).  The first two are homogeneous in
    (X, Y), so they are feasible iff the strict LMIs are, which is iff the
    guaranteed-cost LMI is (module docstring); with unit margins
    infeasibility is detected cleanly.  The third keeps the minimiser of
    tr X + t attained (the gain cannot run off to infinity).
    """
    n = problem.n
    c = 1.0 if constant else 0.0
    eye = np.eye(n)
    blocks = [X - c * eye]
    for H, G in problem.pairs:
        blocks.append(-(H @ X + X @ H.T - G @ Y - Y.T @ G.T) - c * eye)
    gram = np.zeros((n + 1, n + 1))
    gram[0, 0] = t
    gram[0, 1:] = Y[0]
    gram[1:, 0] = Y[0]
    gram[1:, 1:] = X
    blocks.append(gram)
    return blocks


def _stabilize(problem: _Problem, backend: str, solver: str):
    """Minimise tr X + t subject to :func:`_stabilization_blocks`; return (K, P, status, ok)."""
    n = problem.n
    ns = n * (n + 1) // 2
    basis = _sym_basis(n)
    ny = n if problem.variant == "optimal" else 1
    if backend == "drake":
        N = ns + ny + 1

        def unpack(z):
            X = np.tensordot(z[:ns], basis, axes=1)
            Y = z[ns:ns + n].reshape(1, n) if problem.variant == "optimal" else z[ns] * problem.G0.T
            return X, Y, z[-1]

        constants = _stabilization_blocks(problem, *unpack(np.zeros(N)), constant=True)
        coefficients = [[F] for F in constants]
        for k in range(N):
            e = np.zeros(N)
            e[k] = 1.0
            for lst, F in zip(coefficients, _stabilization_blocks(problem, *unpack(e), constant=False)):
                lst.append(F)
        cost = np.zeros(N)
        cost[:ns] = basis.trace(axis1=1, axis2=2)
        cost[-1] = 1.0
        z, status, ok = _drake_solve(coefficients, cost, solver)
        if not ok:
            return None, None, status, False
        X, Y, _ = unpack(z)
    else:
        import cvxpy as cp

        Xv, Yv = _cvxpy_variables(problem)
        t = cp.Variable((1, 1))
        constraints = [Xv >> np.eye(n)]
        for H, G in problem.pairs:
            L = H @ Xv + Xv @ H.T - G @ Yv - Yv.T @ G.T
            constraints.append(0.5 * (L + L.T) << -np.eye(n))
        gram = cp.bmat([[t, Yv], [Yv.T, Xv]])
        constraints.append(0.5 * (gram + gram.T) >> 0)
        status, ok = _cvxpy_solve(cp.Problem(cp.Minimize(cp.trace(Xv) + t[0, 0]), constraints), solver)
        if not ok:
            return None, None, status, False
        X, Y = np.asarray(Xv.value), np.asarray(Yv.value).reshape(1, n)
    P = np.linalg.inv(0.5 * (X + X.T))
    return (Y @ P).reshape(n), 0.5 * (P + P.T), status, True


# ---------------------------------------------------------------------------
# Design
# ---------------------------------------------------------------------------


def _make_problem(vertices, nominal, weights, variant, backend, solver, margin) -> _Problem:
    """Validate the arguments of :func:`design_robust_gain` and collect them."""
    if variant not in ("optimal", "structured"):
        raise ValueError(f"variant must be 'optimal' or 'structured', got {variant!r}")
    if backend not in ("drake", "cvxpy"):
        raise ValueError(f"backend must be 'drake' or 'cvxpy', got {backend!r}")
    allowed = _DRAKE_SOLVERS if backend == "drake" else _CVXPY_SOLVERS
    if solver not in allowed:
        raise ValueError(f"solver for backend {backend!r} must be one of {allowed}, got {solver!r}")
    if not (math.isfinite(margin) and margin > 0):
        raise ValueError(f"margin must be a positive finite number, got {margin!r}")
    pairs = _as_pairs(vertices)
    n = pairs[0][0].shape[0]
    if nominal is None:
        G0 = sum(G for _, G in pairs) / len(pairs)
    else:
        H0, G0 = _as_pair(nominal)
        if H0.shape[0] != n:
            raise ValueError("nominal and vertices have different state dimensions")
    if weights is None:
        weights = DesignWeights(state=(1.0,) * n, input=1.0, rationale="identity")
    if len(weights.state) != n:
        raise ValueError(f"weights.state has {len(weights.state)} entries, the plant has {n} states")
    problem = _Problem(pairs=pairs, G0=G0, Q_half=np.diag(np.sqrt(weights.state)),
                       R_half=np.array([[math.sqrt(weights.input)]]), margin=float(margin),
                       variant=variant, weights=weights)
    return problem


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
        ``.G`` (e.g. ``aurv_drake.linearization.Vertex``) are accepted.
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
    problem = _make_problem(vertices, nominal, weights, variant, backend, solver, margin)
    weights = problem.weights
    n = problem.n
    G0 = problem.G0
    importlib.import_module("pydrake.solvers" if backend == "drake" else "cvxpy")  # not timed
    start = time.perf_counter()
    solve = _solve_drake if backend == "drake" else _solve_cvxpy
    X, Y, Z, status, ok = solve(problem, solver)
    seconds = time.perf_counter() - start
    if not ok:
        # Interior-point solvers often report a numerical error rather than
        # infeasibility here (X -> 0 is almost feasible for tiny margins); the
        # normalised stabilisation LMI tells the two cases apart.
        _, _, feasibility_status, feasible = _stabilize(problem, backend, solver)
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
    for block in _psd_blocks(problem, X, Y, Z, constant=True):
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


# ---------------------------------------------------------------------------
# The solved program itself (for solver-level tests)
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DesignProgram:
    r"""The guaranteed-cost program of :func:`design_robust_gain`, solved, with its duals.

    An accessor for tests in the style of cvxpy's ``solver_test_helpers``
    (primal feasibility, dual cone, complementarity, objective); the design
    path itself uses none of it.  The program is built by the same code as
    :func:`design_robust_gain`, so ``K`` and ``P`` are bit-identical to that
    design's.

    Every constraint is "the matrix ``slacks[j]`` is PSD", in the order of
    ``labels``: ``"X >= eps I"``, ``"vertex 0"``, ... (the vertex LMI
    :math:`-M_i - \epsilon I \succeq 0`), ``"gram"``
    (:math:`[[Z, I], [I, X]] \succeq 0`).  ``duals[j]`` is the solver's dual
    matrix of that constraint (same shape, symmetric): Drake's
    ``result.GetDualSolution(binding)`` (the lower triangle by columns) made
    symmetric, or cvxpy's ``constraint.dual_value``.  At an optimum each
    dual is PSD and ``trace(duals[j] @ slacks[j]) = 0``.

    Attributes
    ----------
    backend, solver, status : str
    ok : bool
        The solver reported an accurate optimum.
    objective : float
        Optimal value reported by the solver (Drake ``get_optimal_cost()``,
        cvxpy ``problem.value``): tr Z.
    X, Y, Z : ndarray
        Decision matrices at the solution (Y = K X, shape (1, n)).
    K, P : ndarray
        Gain and Lyapunov matrix, computed exactly as :func:`design_robust_gain` does.
    labels : tuple of str
    slacks, duals : tuple of ndarray
    constraints : tuple
        Drake LMI bindings or cvxpy constraints, in ``labels`` order.
    program : MathematicalProgram or cvxpy.Problem
    lmi_coefficients : list of list of ndarray or None
        Drake only: per constraint [F0, F1, ...], slack(z) = F0 + sum_k z_k F_k.
    cost : ndarray or None
        Drake only: c with objective c^T z.
    z : ndarray or None
        Drake only: the decision vector at the solution.
    """

    backend: str
    solver: str
    status: str
    ok: bool
    objective: float
    X: np.ndarray
    Y: np.ndarray
    Z: np.ndarray
    K: np.ndarray
    P: np.ndarray
    labels: tuple[str, ...]
    slacks: tuple[np.ndarray, ...]
    duals: tuple[np.ndarray, ...]
    constraints: tuple
    program: Any
    lmi_coefficients: list | None = None
    cost: np.ndarray | None = None
    z: np.ndarray | None = None


def design_program(vertices, nominal=None, *, weights: DesignWeights | None = None, variant: str = "optimal",
                   backend: str = "drake", solver: str = "clarabel", margin: float = 1e-6) -> DesignProgram:
    """Build and solve the program of :func:`design_robust_gain`; return it with its duals.

    Same arguments as :func:`design_robust_gain`.  No certificate is checked
    and nothing is raised on a failed solve (``ok`` is False then and the
    arrays may be NaN); Drake's CSDP interface returns no duals (``duals`` is
    then empty).
    """
    problem = _make_problem(vertices, nominal, weights, variant, backend, solver, margin)
    n = problem.n
    labels = ("X >= eps I", *(f"vertex {i}" for i in range(len(problem.pairs))), "gram")
    if backend == "drake":
        from pydrake.math import ToSymmetricMatrixFromLowerTriangularColumns

        coefficients = _drake_lmi_coefficients(problem)
        cost = _drake_cost(problem)
        prog, variables, bindings = _drake_program(coefficients, cost)
        result, status, ok = _drake_run(prog, solver)
        z = np.asarray(result.GetSolution(variables), dtype=float)
        X, Y, Z = _unpack(problem, z)
        slacks = tuple(F[0] + np.tensordot(z, np.array(F[1:]), axes=1) for F in coefficients)
        duals = () if solver == "csdp" else tuple(
            np.asarray(ToSymmetricMatrixFromLowerTriangularColumns(result.GetDualSolution(b)), dtype=float)
            for b in bindings)
        objective = float(result.get_optimal_cost())
        constraints, program, extra = tuple(bindings), prog, dict(lmi_coefficients=coefficients, cost=cost, z=z)
    else:
        program, Xv, Yv, Zv, cvx_constraints = _cvxpy_program(problem)
        status, ok = _cvxpy_solve(program, solver)
        nan = np.full((n, n), np.nan)
        X = nan if Xv.value is None else 0.5 * (np.asarray(Xv.value) + np.asarray(Xv.value).T)
        Y = np.full((1, n), np.nan) if Yv.value is None else np.asarray(Yv.value).reshape(1, n)
        Z = nan if Zv.value is None else np.asarray(Zv.value)
        slacks = tuple(np.asarray(c.args[0].value, dtype=float) if c.args[0].value is not None else None
                       for c in cvx_constraints)
        duals = tuple(np.asarray(c.dual_value, dtype=float) if c.dual_value is not None else None
                      for c in cvx_constraints)
        objective = float(program.value) if program.value is not None else math.nan
        constraints, extra = tuple(cvx_constraints), {}
    with np.errstate(all="ignore"):
        try:
            P = np.linalg.inv(X)
        except np.linalg.LinAlgError:
            P = np.full((n, n), np.nan)
    P = 0.5 * (P + P.T)
    K = (Y @ P).reshape(n)
    return DesignProgram(backend=backend, solver=solver, status=status, ok=bool(ok), objective=objective, X=X,
                         Y=Y, Z=Z, K=K, P=P, labels=labels, slacks=slacks, duals=duals, constraints=constraints,
                         program=program, **extra)


# ---------------------------------------------------------------------------
# Audit of the printed designs
# ---------------------------------------------------------------------------


def cascade_stable_yaw_gain_range(H, G, K) -> tuple[float, float] | None:
    r"""Range of K_psi > 0 for which the yaw cascade of Theorem 2 is Hurwitz.

    With :math:`r_D = -K_\psi \psi` (eq. 29), :math:`\dot\psi = r` (eq. 32) and
    the rudder :math:`\delta = -K [v, r - r_D] = -K_1 v - K_2 (r + K_\psi \psi)`,
    the linear loop on :math:`(v, r, \psi)` is

    .. math:: A(K_\psi) = \begin{pmatrix} A_{cl} & b K_\psi \\ 0\;\;1 & 0 \end{pmatrix},
              \quad A_{cl} = H - G K, \quad b = -G K_2 ,

    whose characteristic polynomial (block determinant) is
    :math:`s^3 + a_2 s^2 + a_1 s + a_0` with :math:`a_2 = -\operatorname{tr} A_{cl}`,
    :math:`a_1 = \det A_{cl} - b_2 K_\psi`,
    :math:`a_0 = -K_\psi (A_{cl,21} b_1 - A_{cl,11} b_2)`.  Routh-Hurwitz
    (:math:`a_2 > 0, a_0 > 0, a_2 a_1 > a_0`) gives linear inequalities in
    :math:`K_\psi`, so the set is an open interval, computed exactly.

    Parameters
    ----------
    H : array_like, shape (2, 2)
        Horizontal-plane (v, r) state matrix.
    G : array_like, shape (2,) or (2, 1)
    K : array_like, shape (2,)
        Gain on (v, r - r_D) [rad per m/s, rad per rad/s].

    Returns
    -------
    (lo, hi) or None
        The open interval (lo, hi) of stabilising K_psi > 0 [1/s]; ``hi`` is
        ``inf`` if unbounded; None if no K_psi > 0 stabilises.
    """
    H, G = _as_pair((H, G))
    if H.shape != (2, 2):
        raise ValueError(f"the yaw cascade needs the 2-state (v, r) model, got H of shape {H.shape}")
    K = _flat_gain(K, 2)
    A = H - G @ K.reshape(1, 2)
    b = -G[:, 0] * K[1]
    # Each Routh-Hurwitz condition as c + d K_psi > 0.
    a2 = -np.trace(A)
    a1_c, a1_d = np.linalg.det(A), -b[1]
    a0_d = -(A[1, 0] * b[0] - A[0, 0] * b[1])
    conditions = [(a2, 0.0), (0.0, a0_d), (a1_c, a1_d), (a2 * a1_c, a2 * a1_d - a0_d)]
    lo, hi = 0.0, math.inf
    for c, d in conditions:
        scale = max(abs(c), abs(d), 1e-300)
        if abs(d) <= 1e-14 * scale:
            if c <= 0.0:
                return None
            continue
        root = -c / d
        if d > 0:
            lo = max(lo, root)
        else:
            hi = min(hi, root)
    if not lo < hi:
        return None
    return float(lo), float(hi)


def guaranteed_cost_violation(P, Q, R, K, vertices) -> list[float]:
    """Largest eigenvalue of (H_i - G_i K)^T P + P (H_i - G_i K) + Q + K^T R K per vertex.

    Non-positive values mean P bounds the LQR cost with weights (Q, R) at that
    vertex (the optimal variant's condition); used to test whether a printed
    (P, Q, R) is an optimal-control certificate at all.
    """
    pairs = _as_pairs(vertices)
    n = pairs[0][0].shape[0]
    K = _flat_gain(K, n).reshape(1, n)
    P, Q, R = (np.asarray(M, dtype=float) for M in (P, Q, R))
    values = []
    for H, G in pairs:
        closed = H - G @ K
        M = closed.T @ P + P @ closed + Q + K.T @ np.atleast_2d(R) @ K
        values.append(float(np.linalg.eigvalsh(0.5 * (M + M.T)).max()))
    return values


def audit_printed_design(P, Q, R, K, nominal, vertices, *, cascade: bool = False) -> dict:
    """Audit a printed design (P, Q, R, K) against its nominal model and vertices.

    Parameters
    ----------
    P : array_like, shape (n, n)
        Printed Lyapunov matrix.
    Q : array_like, shape (n, n)
        Printed state weight.  It enters no condition of Section 4, so it is
        only validated here; see :func:`guaranteed_cost_violation`.
    R : array_like, shape (1, 1) or scalar
    K : array_like, shape (n,)
        Printed gain (u = -K x, eq. 50).
    nominal : (H, G)
        Nominal model; its G is used for K = R^-1 G^T P (eq. 53, corrected).
    vertices : sequence of (H, G)
    cascade : bool
        Horizontal plane: add the K_psi range of the yaw cascade (Theorem 2)
        that is Hurwitz at the nominal model and at every vertex.

    Returns
    -------
    dict
        ``{"K", "K_recomputed", "P_eigenvalues", "common_lyapunov",
        "closed_loop_max_real": {"nominal", "vertices"}}`` and, with
        ``cascade``, ``"cascade_stable_K_psi_range": [lo, hi]`` (``hi`` may be
        ``inf``; None if empty).  ``common_lyapunov`` is True iff P > 0 and
        every vertex Lyapunov matrix is < 0 with the printed K.
    """
    H0, G0 = _as_pair(nominal)
    pairs = _as_pairs(vertices)
    n = H0.shape[0]
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R = np.atleast_2d(np.asarray(R, dtype=float))
    if P.shape != (n, n) or Q.shape != (n, n) or R.shape != (1, 1):
        raise ValueError("P, Q must be n x n and R 1 x 1")
    K = _flat_gain(K, n)
    K_recomputed = np.linalg.solve(R, G0.T @ P).reshape(n)
    certificate = certify(K, P, pairs)
    nominal_real = float(np.linalg.eigvals(H0 - G0 @ K.reshape(1, n)).real.max())
    audit = {
        "K": [float(k) for k in K],
        "K_recomputed": [float(k) for k in K_recomputed],
        "P_eigenvalues": [float(v) for v in np.linalg.eigvalsh(0.5 * (P + P.T))],
        "common_lyapunov": bool(certificate.P_min_eig > 0 and all(v < 0 for v in certificate.lyapunov_max_eig)),
        "closed_loop_max_real": {"nominal": nominal_real,
                                 "vertices": [float(v) for v in certificate.closed_loop_max_real]},
    }
    if cascade:
        lo, hi = 0.0, math.inf
        empty = False
        for H, G in [(H0, G0)] + pairs:
            interval = cascade_stable_yaw_gain_range(H, G, K)
            if interval is None:
                empty = True
                break
            lo, hi = max(lo, interval[0]), min(hi, interval[1])
        audit["cascade_stable_K_psi_range"] = None if empty or not lo < hi else [float(lo), float(hi)]
    return audit


# ---------------------------------------------------------------------------
# Margins
# ---------------------------------------------------------------------------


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
    grid = np.arange(step, upper + 0.5 * step, step)
    for p in grid:
        p = float(min(p, upper))
        try:
            ok = test(p)
        except ValueError:
            ok, domain = False, True
        if ok:
            passed = p
        else:
            failed = p
            break
    if failed is None:
        warnings.warn(f"{what}: still passing at the search bound {upper} %", UncertaintyCapWarning,
                      stacklevel=3)
        return passed
    while failed - passed > tol:
        mid = 0.5 * (passed + failed)
        try:
            ok = test(mid)
        except ValueError:
            ok, domain = False, True
        if ok:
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
    problem = _make_problem(vertices, nominal, None, variant, backend, solver, 1.0)
    K, P, _, ok = _stabilize(problem, backend, solver)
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
        nominal = _as_pair(list(vertices_at(0.0))[0])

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
        pairs = _as_pairs(vertices_at(p))
        gain = _flat_gain(K, pairs[0][0].shape[0]).reshape(1, -1)
        return all(np.linalg.eigvals(H - G @ gain).real.max() < 0.0 for H, G in pairs)

    return _largest_passing(test, upper, step, tol, "paper_gain_max_uncertainty")


# ---------------------------------------------------------------------------
# One call for the study
# ---------------------------------------------------------------------------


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
        (``aurv_drake.paper.VERTICAL`` / ``HORIZONTAL``).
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
                         "e.g. aurv_drake.paper.VERTICAL); the library does not import the study")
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
