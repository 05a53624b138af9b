r"""The robust-design LMIs of Section 4 as numeric data: weights, certificate, affine maps.

Everything the two solver stacks (:mod:`aurv_drake.design.synthesis_backends`) share
and nothing that needs a solver:

* :class:`DesignWeights` (Q, R of the guaranteed-cost design) and the default
  weights of each plane (:func:`default_weights`);
* :class:`Certificate` and :func:`certify`: the numerical check of a design
  (K, P) on the vertices, recomputed from eigenvalues after every solve;
* the design LMIs of :mod:`aurv_drake.design.synthesis` (module docstring: the
  optimal and structured variants, the stabilisation LMI) written once as
  affine maps of the decision variables: :func:`psd_blocks` (evaluated at a
  point, for residual checks) and :func:`drake_lmi_coefficients` (the
  coefficient matrices F0, F1, ... of Drake's
  ``AddLinearMatrixInequalityConstraint``);
* the errors and warnings of the design and margin searches.

Units: states are the plane's (w [m/s], q [rad/s], theta [rad]) or
(v [m/s], r [rad/s]); the input is the fin angle [rad]; K is in rad per state
unit.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

__all__ = [
    "InfeasibleDesignError",
    "CertificateError",
    "UncertaintyCapWarning",
    "DesignWeights",
    "VERTICAL_WEIGHTS",
    "HORIZONTAL_WEIGHTS",
    "default_weights",
    "Certificate",
    "certify",
]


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


# ---------------------------------------------------------------- weights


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


# ---------------------------------------------------------------- certificate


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


# ---------------------------------------------------------------- input normalisation


def as_pair(vertex) -> tuple[np.ndarray, np.ndarray]:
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


def as_pairs(vertices) -> list[tuple[np.ndarray, np.ndarray]]:
    pairs = [as_pair(v) for v in vertices]
    if not pairs:
        raise ValueError("at least one vertex is required")
    n = pairs[0][0].shape[0]
    if any(H.shape[0] != n for H, _ in pairs):
        raise ValueError("all vertices must have the same state dimension")
    return pairs


def flat_gain(K, n: int) -> np.ndarray:
    K = np.asarray(K, dtype=float).reshape(-1)
    if K.shape != (n,):
        raise ValueError(f"K must have {n} entries (single input), got shape {np.shape(K)}")
    return K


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
    pairs = as_pairs(vertices)
    n = pairs[0][0].shape[0]
    K = flat_gain(K, n).reshape(1, n)
    P = np.asarray(P, dtype=float)
    P = 0.5 * (P + P.T)
    lyapunov, real = [], []
    for H, G in pairs:
        closed = H - G @ K
        lyapunov.append(float(np.linalg.eigvalsh(closed.T @ P + P @ closed).max()))
        real.append(float(np.linalg.eigvals(closed).real.max()))
    return Certificate(P_min_eig=float(np.linalg.eigvalsh(P).min()),
                       lyapunov_max_eig=tuple(lyapunov), closed_loop_max_real=tuple(real))


# ---------------------------------------------------------------- the LMIs, once, as numeric affine maps


@dataclass
class Problem:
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
def sym_basis(n: int) -> np.ndarray:
    """Basis S_ab (a <= b) of symmetric n x n matrices (E_ab + E_ba, or E_aa), shape (n(n+1)/2, n, n)."""
    rows, cols = np.triu_indices(n)
    basis = np.zeros((rows.size, n, n))
    basis[np.arange(rows.size), rows, cols] = 1.0
    basis[np.arange(rows.size), cols, rows] = 1.0
    basis.setflags(write=False)
    return basis


def psd_blocks(problem: Problem, X, Y, Z, constant: bool) -> list[np.ndarray]:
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


def unpack(problem: Problem, z: np.ndarray):
    """(X, Y, Z) from the Drake decision vector z = [x, y or rho, z]."""
    n = problem.n
    basis = sym_basis(n)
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


def num_vars(problem: Problem) -> int:
    n = problem.n
    ns = n * (n + 1) // 2
    return 2 * ns + (n if problem.variant == "optimal" else 1)


def drake_lmi_coefficients(problem: Problem) -> list[list[np.ndarray]]:
    """For each PSD block of :func:`psd_blocks`, [F0, F1, ...] with block(z) = F0 + sum_k z_k F_k.

    Written out per variable group (vectorised over the basis) rather than by
    evaluating the blocks N + 1 times; ``tests`` check it against
    :func:`psd_blocks`.
    """
    n = problem.n
    basis = sym_basis(n)
    ns = basis.shape[0]
    if problem.variant == "optimal":
        y_basis = np.eye(n).reshape(n, 1, n)  # Y = e_j^T
    else:
        y_basis = problem.G0.T.reshape(1, 1, n)  # Y = rho G_0^T
    ny = y_basis.shape[0]
    N = 2 * ns + ny
    size = 2 * n + 1
    constants = psd_blocks(problem, np.zeros((n, n)), np.zeros((1, n)), np.zeros((n, n)), constant=True)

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


def stabilization_blocks(problem: Problem, X, Y, t, constant: bool) -> list[np.ndarray]:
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
