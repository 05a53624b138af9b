"""The two solver stacks of the robust design: Drake's MathematicalProgram and cvxpy.

``backend="drake"`` builds a :class:`pydrake.solvers.MathematicalProgram`
directly from the numeric LMI coefficients of :mod:`aurv_drake.design.lmi`
(``AddLinearMatrixInequalityConstraint(F, vars)``, no symbolic parsing) and
solves it with Clarabel (default), SCS or CSDP.  ``backend="cvxpy"`` writes the
same problem in cvxpy's modelling language and solves it with Clarabel (or
SCS).  Neither status string is trusted by :func:`aurv_drake.design.synthesis.design_robust_gain`,
which re-checks every returned point.

Also here: :func:`make_problem` (argument validation, shared by the design,
the margins and :func:`design_program`), the normalised stabilisation solve
(:func:`stabilize`) and :func:`design_program`, the solved program with its
duals for solver-level tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aurv_drake.design.lmi import (
    DesignWeights,
    as_pair,
    as_pairs,
    drake_lmi_coefficients,
    num_vars,
    Problem,
    stabilization_blocks,
    sym_basis,
    unpack,
)

__all__ = ["DesignProgram", "design_program"]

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


def _drake_cost(problem: Problem) -> np.ndarray:
    """Cost vector c of the Drake program: c^T z = tr Z."""
    N = num_vars(problem)
    ns = problem.n * (problem.n + 1) // 2
    cost = np.zeros(N)
    cost[N - ns:] = sym_basis(problem.n).trace(axis1=1, axis2=2)  # tr Z
    return cost


def solve_drake(problem: Problem, solver: str):
    """Guaranteed-cost LMI with Drake; return (X, Y, Z, status, ok)."""
    z, status, ok = _drake_solve(drake_lmi_coefficients(problem), _drake_cost(problem), solver)
    if not ok:
        return None, None, None, status, False
    X, Y, Z = unpack(problem, z)
    return X, Y, Z, status, True


def _cvxpy_variables(problem: Problem):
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


def _cvxpy_program(problem: Problem):
    """The guaranteed-cost program in cvxpy; return (program, X, Y, Z, constraints).

    ``constraints`` are in the order of :func:`psd_blocks`: X >= eps I, one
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


def solve_cvxpy(problem: Problem, solver: str):
    """Same program written in cvxpy's modelling language; return (X, Y, Z, status, ok)."""
    n = problem.n
    program, X, Y, Z, _ = _cvxpy_program(problem)
    status, ok = _cvxpy_solve(program, solver)
    if not ok:
        return None, None, None, status, False
    Xv = np.asarray(X.value)
    return 0.5 * (Xv + Xv.T), np.asarray(Y.value).reshape(1, n), np.asarray(Z.value), status, True


def stabilize(problem: Problem, backend: str, solver: str):
    """Minimise tr X + t subject to :func:`stabilization_blocks`; return (K, P, status, ok)."""
    n = problem.n
    ns = n * (n + 1) // 2
    basis = sym_basis(n)
    ny = n if problem.variant == "optimal" else 1
    if backend == "drake":
        N = ns + ny + 1

        def unpack(z):
            X = np.tensordot(z[:ns], basis, axes=1)
            Y = z[ns:ns + n].reshape(1, n) if problem.variant == "optimal" else z[ns] * problem.G0.T
            return X, Y, z[-1]

        constants = stabilization_blocks(problem, *unpack(np.zeros(N)), constant=True)
        coefficients = [[F] for F in constants]
        for k in range(N):
            e = np.zeros(N)
            e[k] = 1.0
            for lst, F in zip(coefficients, stabilization_blocks(problem, *unpack(e), constant=False)):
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


# ---------------------------------------------------------------- arguments


def make_problem(vertices, nominal, weights, variant, backend, solver, margin) -> Problem:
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
    pairs = as_pairs(vertices)
    n = pairs[0][0].shape[0]
    if nominal is None:
        G0 = sum(G for _, G in pairs) / len(pairs)
    else:
        H0, G0 = as_pair(nominal)
        if H0.shape[0] != n:
            raise ValueError("nominal and vertices have different state dimensions")
    if weights is None:
        weights = DesignWeights(state=(1.0,) * n, input=1.0, rationale="identity")
    if len(weights.state) != n:
        raise ValueError(f"weights.state has {len(weights.state)} entries, the plant has {n} states")
    problem = Problem(pairs=pairs, G0=G0, Q_half=np.diag(np.sqrt(weights.state)),
                       R_half=np.array([[math.sqrt(weights.input)]]), margin=float(margin),
                       variant=variant, weights=weights)
    return problem


# ---------------------------------------------------------------- the solved program itself (for solver-level tests)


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
    problem = make_problem(vertices, nominal, weights, variant, backend, solver, margin)
    n = problem.n
    labels = ("X >= eps I", *(f"vertex {i}" for i in range(len(problem.pairs))), "gram")
    if backend == "drake":
        from pydrake.math import ToSymmetricMatrixFromLowerTriangularColumns

        coefficients = drake_lmi_coefficients(problem)
        cost = _drake_cost(problem)
        prog, variables, bindings = _drake_program(coefficients, cost)
        result, status, ok = _drake_run(prog, solver)
        z = np.asarray(result.GetSolution(variables), dtype=float)
        X, Y, Z = unpack(problem, z)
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
