"""Audit of the paper's printed designs (Section 5): Lyapunov check, recomputed gain, yaw cascade range.

:func:`audit_printed_design` checks a printed (P, Q, R, K) against its nominal
model and vertices; :func:`guaranteed_cost_violation` tests whether a printed
(P, Q, R) is a guaranteed-cost certificate at all;
:func:`cascade_stable_yaw_gain_range` gives, exactly, the heading gains K_psi
for which the yaw cascade of Theorem 2 is Hurwitz.
"""

from __future__ import annotations

import math

import numpy as np

from pydrake.solvers import ClarabelSolver, MathematicalProgram

from aurv_drake.design.linearization import polytope_vertices
from aurv_drake.design.lmi import as_pair, as_pairs, certify, flat_gain
from aurv_drake.model.controllers import plane_state_size
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model.plant import SURGE_SPEED

__all__ = ["cascade_stable_yaw_gain_range", "guaranteed_cost_violation", "audit_printed_design", "robust_certificate"]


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
    H, G = as_pair((H, G))
    if H.shape != (2, 2):
        raise ValueError(f"the yaw cascade needs the 2-state (v, r) model, got H of shape {H.shape}")
    K = flat_gain(K, 2)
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
    pairs = as_pairs(vertices)
    n = pairs[0][0].shape[0]
    K = flat_gain(K, n).reshape(1, n)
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
    H0, G0 = as_pair(nominal)
    pairs = as_pairs(vertices)
    n = H0.shape[0]
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R = np.atleast_2d(np.asarray(R, dtype=float))
    if P.shape != (n, n) or Q.shape != (n, n) or R.shape != (1, 1):
        raise ValueError("P, Q must be n x n and R 1 x 1")
    K = flat_gain(K, n)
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


def robust_certificate(K, plane: str, percent: float = 10.0, parameters: InfanteParameters | None = None,
                       speed: float = SURGE_SPEED):
    """The quadratic-stability certificate of u = -K e on the ±``percent`` polytope (eqs. 38-39).

    For the corrected laws (:mod:`aurv_drake.model.corrected`) and any given gain.  This finds, for the given K, a common P with P ⪰ I and
    (H_i - G_i K)^T P + P (H_i - G_i K) ⪯ -I on every vertex
    (:func:`aurv_drake.design.linearization.polytope_vertices`), minimising tr P.
    The result is then checked by :func:`aurv_drake.design.synthesis.certify`
    (eigenvalues only).  With the trim feed-forward the error dynamics about
    x* have the same (H_i, G_i), so this is the certificate of the corrected
    inner loop too.

    Returns
    -------
    (Certificate, P)
    """
    vertices = polytope_vertices(plane, percent, parameters, speed=speed)
    n = plane_state_size(plane)
    gain = np.asarray(K, dtype=float).reshape(1, n)
    basis = []
    for i in range(n):
        for j in range(i, n):
            E = np.zeros((n, n))
            E[i, j] = E[j, i] = 1.0
            basis.append(E)
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(len(basis), "p")
    prog.AddLinearCost(np.array([np.trace(E) for E in basis]), 0.0, z)
    prog.AddLinearMatrixInequalityConstraint([-np.eye(n)] + basis, z)
    for vertex in vertices:
        closed = vertex.H - vertex.G.reshape(n, 1) @ gain
        prog.AddLinearMatrixInequalityConstraint(
            [-np.eye(n)] + [-(closed.T @ E + E @ closed) for E in basis], z)
    result = ClarabelSolver().Solve(prog)
    values = result.GetSolution(z) if result.is_success() else np.zeros(len(basis))
    P = sum(value * E for value, E in zip(values, basis))
    return certify(gain, P, vertices), P
