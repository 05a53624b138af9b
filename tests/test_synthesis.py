"""Tests of aurv_drake.design.synthesis (robust gains of Section 4).

In the manner of cvxpy's solver_test_helpers: every solve is checked on
numbers (eigenvalues recomputed here, objectives against an independent
Riccati solution), never on a status string.
"""

from __future__ import annotations

import importlib.util
import inspect
import json
import math
import sys
import types
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # `study` is a namespace package at the repository root
    sys.path.insert(0, str(ROOT))

from aurv_drake.design import lmi, synthesis, synthesis_backends  # noqa: E402
from aurv_drake.design.synthesis import (  # noqa: E402
    HORIZONTAL_WEIGHTS,
    PAPER_CORRECTIONS,
    VERTICAL_WEIGHTS,
    CertificateError,
    DesignWeights,
    InfeasibleDesignError,
    UncertaintyCapWarning,
    audit_printed_design,
    cascade_stable_yaw_gain_range,
    certify,
    design_robust_gain,
    guaranteed_cost_violation,
    is_quadratically_stabilizable,
    max_feasible_uncertainty,
    paper_gain_max_uncertainty,
)
from aurv_drake.model import paper  # noqa: E402
from study.paper.plane_synthesis import synthesis_section  # noqa: E402

PLANES = {"vertical": paper.VERTICAL, "horizontal": paper.HORIZONTAL}
WEIGHTS = {"vertical": VERTICAL_WEIGHTS, "horizontal": HORIZONTAL_WEIGHTS}


def printed_vertices(plane):
    return [(v["H"], v["G"]) for v in PLANES[plane]["vertices"]]


def nominal(plane):
    return PLANES[plane]["H"], PLANES[plane]["G"]


def stand_in_vertices_at(plane):
    """Stand-in for linearization.polytope_vertices: printed deviations scaled linearly in p."""
    H0, G0 = nominal(plane)

    def vertices_at(percent):
        t = percent / paper.UNCERTAINTY_PERCENT
        return [(H0 + t * (H - H0), G0 + t * (G - G0)) for H, G in printed_vertices(plane)]

    return vertices_at


def rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.abs(a - b).max() / np.abs(b).max())


def lqr(H, G, weights):
    P = solve_continuous_are(H, np.reshape(G, (-1, 1)), weights.Q, weights.R)
    return P, (np.reshape(G, (1, -1)) @ P / weights.input).ravel()


def independent_certificate(K, P, vertices):
    """Eigenvalue checks written out again, independently of synthesis.certify."""
    K = np.reshape(K, (1, -1))
    assert np.allclose(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0
    for H, G in vertices:
        A = H - np.reshape(G, (-1, 1)) @ K
        assert np.linalg.eigvalsh(A.T @ P + P @ A).max() < 0
        assert np.linalg.eigvals(A).real.max() < 0


# --------------------------------------------------------------------------- data


def test_corrections_are_data():
    assert len(PAPER_CORRECTIONS) >= 5
    for entry in PAPER_CORRECTIONS:
        assert set(entry) == {"item", "paper", "ours", "reason"}
        assert all(isinstance(value, str) and value for value in entry.values())
    json.dumps(PAPER_CORRECTIONS)
    by_item = {entry["item"]: entry for entry in PAPER_CORRECTIONS}
    assert len(by_item) == len(PAPER_CORRECTIONS)  # one record per item
    # The values say what the code does.
    strict = by_item["Strictness"]
    assert "default 1e-6" in strict["ours"]
    assert inspect.signature(design_robust_gain).parameters["margin"].default == 1e-6
    weights = by_item["Horizontal-plane weights"]
    assert "119.9299" in weights["paper"] and "R = 1/0.4²" in weights["ours"]
    assert HORIZONTAL_WEIGHTS.state == (4.0, 4.0) and HORIZONTAL_WEIGHTS.input == pytest.approx(6.25, rel=1e-15)
    assert "K = R⁻¹ G_0ᵀ P" in by_item["Input matrix in the gain, eqs. (52)-(53)"]["ours"]


def test_weights():
    printed = paper.VERTICAL
    assert VERTICAL_WEIGHTS.input / VERTICAL_WEIGHTS.state[0] == pytest.approx(
        printed["R"][0, 0] / printed["Q"][0, 0], rel=1e-12)
    assert HORIZONTAL_WEIGHTS.Q.shape == (2, 2) and HORIZONTAL_WEIGHTS.R.shape == (1, 1)
    with pytest.raises(ValueError):
        DesignWeights(state=(1.0, -1.0), input=1.0)
    with pytest.raises(ValueError):
        DesignWeights(state=(1.0,), input=0.0)
    with pytest.raises(Exception):
        VERTICAL_WEIGHTS.input = 2.0  # frozen


# --------------------------------------------------------------------------- LMI plumbing


@pytest.mark.parametrize("variant", ["optimal", "structured"])
def test_drake_coefficients_match_blocks(variant):
    problem = synthesis_backends.make_problem(printed_vertices("vertical"), nominal("vertical"),
                                               DesignWeights(state=(1.0, 2.0, 3.0), input=0.7), variant, "drake",
                                               "clarabel", 1e-3)
    coefficients = lmi.drake_lmi_coefficients(problem)
    z = np.random.default_rng(0).normal(size=lmi.num_vars(problem))
    expected = lmi.psd_blocks(problem, *lmi.unpack(problem, z), constant=True)
    assert len(coefficients) == len(expected) == 6
    for F, block in zip(coefficients, expected):
        np.testing.assert_allclose(F[0] + np.tensordot(z, np.array(F[1:]), axes=1), block, atol=1e-13)


# --------------------------------------------------------------------------- single vertex = LQR


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
@pytest.mark.parametrize("backend", ["drake", "cvxpy"])
@pytest.mark.parametrize("variant", ["optimal", "structured"])
def test_single_vertex_reproduces_riccati(plane, backend, variant):
    H, G = nominal(plane)
    weights = WEIGHTS[plane]
    P_are, K_lqr = lqr(H, G, weights)
    design = design_robust_gain([(H, G)], (H, G), weights=weights, variant=variant, backend=backend)
    assert rel(design.P, P_are) < 1e-4
    assert rel(design.K, K_lqr) < 1e-4
    assert design.cost_bound == pytest.approx(np.trace(P_are), rel=1e-4)
    independent_certificate(design.K, design.P, [(H, G)])


def test_scs_single_vertex_reproduces_riccati():
    H, G = nominal("vertical")
    P_are, K_lqr = lqr(H, G, VERTICAL_WEIGHTS)
    design = design_robust_gain([(H, G)], weights=VERTICAL_WEIGHTS, solver="scs")
    assert design.solver == "scs"
    assert rel(design.K, K_lqr) < 1e-3


# --------------------------------------------------------------------------- robust designs


@pytest.fixture(scope="module")
def designs():
    out = {}
    for plane in PLANES:
        for backend in ("drake", "cvxpy"):
            for variant in ("optimal", "structured"):
                out[plane, backend, variant] = design_robust_gain(
                    printed_vertices(plane), nominal(plane), weights=WEIGHTS[plane], variant=variant,
                    backend=backend)
    return out


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
@pytest.mark.parametrize("variant", ["optimal", "structured"])
def test_stacks_agree(designs, plane, variant):
    drake, cvx = designs[plane, "drake", variant], designs[plane, "cvxpy", variant]
    assert rel(drake.K, cvx.K) <= 1e-3
    assert rel(drake.P, cvx.P) <= 1e-3
    assert drake.cost_bound == pytest.approx(cvx.cost_bound, rel=1e-5)


@pytest.mark.parametrize("key", [(p, b, v) for p in ("vertical", "horizontal") for b in ("drake", "cvxpy")
                                 for v in ("optimal", "structured")])
def test_certificates_hold(designs, key):
    plane = key[0]
    design = designs[key]
    vertices = printed_vertices(plane)
    independent_certificate(design.K, design.P, vertices)
    # Stronger: the guaranteed-cost inequality itself (up to solver tolerance).
    assert max(guaranteed_cost_violation(design.P, WEIGHTS[plane].Q, WEIGHTS[plane].R, design.K,
                                         vertices)) < 1e-5
    certificate = design.certificate
    assert certificate.valid
    assert certificate.P_min_eig == pytest.approx(np.linalg.eigvalsh(design.P).min(), rel=1e-12)
    assert len(certificate.lyapunov_max_eig) == len(certificate.closed_loop_max_real) == 4


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_robust_cost_is_bracketed(designs, plane):
    """max_i (vertex LQR cost) <= robust optimal bound <= structured bound."""
    weights = WEIGHTS[plane]
    optimal = designs[plane, "drake", "optimal"]
    worst_vertex = max(np.trace(lqr(H, G, weights)[0]) for H, G in printed_vertices(plane))
    assert worst_vertex <= np.trace(optimal.P) * (1 + 1e-6)
    assert np.trace(optimal.P) <= optimal.cost_bound * (1 + 1e-6)
    assert optimal.cost_bound <= designs[plane, "drake", "structured"].cost_bound * (1 + 1e-6)


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_structured_gain_has_paper_form(designs, plane):
    design = designs[plane, "drake", "structured"]
    G0 = nominal(plane)[1]
    np.testing.assert_allclose(design.K, design.gain_scale * (G0 @ design.P), rtol=1e-6, atol=1e-9)
    assert design.gain_scale > 0  # R = 1 / rho > 0


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_gains_are_sane_for_fins(designs, plane):
    """A state deviation of 0.1 in every component asks well under the 0.4 rad fin limit."""
    K = designs[plane, "drake", "optimal"].K
    assert 0.05 < np.abs(K).max() < 2.0
    assert np.abs(K).sum() * 0.1 < 0.4


def test_csdp_matches_clarabel(designs):
    design = design_robust_gain(printed_vertices("vertical"), nominal("vertical"), weights=VERTICAL_WEIGHTS,
                                solver="csdp")
    assert rel(design.K, designs["vertical", "drake", "optimal"].K) < 1e-3
    independent_certificate(design.K, design.P, printed_vertices("vertical"))


def test_to_dict_shape(designs):
    design = designs["vertical", "drake", "optimal"]
    data = json.loads(json.dumps(design.to_dict()))
    assert set(data) == {"K", "P", "solver", "seconds", "certificate"}
    assert set(data["certificate"]) == {"P_min_eig", "lyapunov_max_eig", "closed_loop_max_real"}
    assert len(data["K"]) == 3 and np.shape(data["P"]) == (3, 3)
    assert data["solver"] == "clarabel" and data["seconds"] == design.seconds
    assert len(data["certificate"]["lyapunov_max_eig"]) == 4
    # Values: the design's own numbers, unchanged by the round trip.
    assert data["K"] == design.K.tolist()
    np.testing.assert_array_equal(data["P"], design.P)
    certificate = design.certificate
    assert data["certificate"]["P_min_eig"] == certificate.P_min_eig > 0
    assert data["certificate"]["lyapunov_max_eig"] == list(certificate.lyapunov_max_eig)
    assert data["certificate"]["closed_loop_max_real"] == list(certificate.closed_loop_max_real)
    assert max(data["certificate"]["closed_loop_max_real"]) < 0


def test_vertex_objects_accepted():
    class Vertex:
        def __init__(self, H, G):
            self.H, self.G, self.parameters = H, G, {}

    vertices = [Vertex(H, G.reshape(-1, 1)) for H, G in printed_vertices("horizontal")]
    design = design_robust_gain(vertices, nominal("horizontal"), weights=HORIZONTAL_WEIGHTS)
    reference = design_robust_gain(printed_vertices("horizontal"), nominal("horizontal"),
                                   weights=HORIZONTAL_WEIGHTS)
    np.testing.assert_allclose(design.K, reference.K, rtol=1e-9)


# --------------------------------------------------------------------------- failures


UNSTABLE = np.array([[0.5, 1.0], [0.0, 0.2]])


@pytest.mark.parametrize("backend", ["drake", "cvxpy"])
@pytest.mark.parametrize("variant", ["optimal", "structured"])
def test_unstabilizable_raises(backend, variant):
    with pytest.raises(InfeasibleDesignError) as info:
        design_robust_gain([(UNSTABLE, np.zeros(2))], (UNSTABLE, np.array([0.0, 1.0])), variant=variant,
                           backend=backend)
    assert "infeasible" in info.value.status.lower()
    assert info.value.backend == backend


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_500_percent_raises(plane):
    with pytest.raises(InfeasibleDesignError) as info:
        design_robust_gain(stand_in_vertices_at(plane)(500.0), nominal(plane), weights=WEIGHTS[plane])
    assert "infeasible" in info.value.status.lower()
    assert not is_quadratically_stabilizable(stand_in_vertices_at(plane)(500.0), nominal(plane))


def test_failed_certificate_is_never_returned(monkeypatch):
    """A solver 'success' with a point that does not certify raises, whatever the status says."""
    H, G = nominal("horizontal")

    def lying_solver(problem, solver):
        n = problem.n
        return np.eye(n), np.zeros((1, n)), 10 * np.eye(n), "Solved", True  # K = 0: H is unstable

    monkeypatch.setattr(synthesis, "solve_drake", lying_solver)
    with pytest.raises(CertificateError):
        design_robust_gain([(H, G)], weights=HORIZONTAL_WEIGHTS)


def test_inaccurate_solve_is_never_returned(monkeypatch):
    H, G = nominal("vertical")
    monkeypatch.setattr(synthesis, "solve_drake",
                        lambda problem, solver: (None, None, None, "AlmostSolved", False))
    with pytest.raises(InfeasibleDesignError) as info:
        design_robust_gain([(H, G)], weights=VERTICAL_WEIGHTS)
    assert info.value.status == "AlmostSolved"  # stabilisable, so the solve's own status is reported


def test_bad_arguments():
    H, G = nominal("vertical")
    with pytest.raises(ValueError):
        design_robust_gain([(H, G)], variant="fastest")
    with pytest.raises(ValueError):
        design_robust_gain([(H, G)], backend="matlab")
    with pytest.raises(ValueError):
        design_robust_gain([(H, G)], backend="cvxpy", solver="csdp")
    with pytest.raises(ValueError):
        design_robust_gain([(H, np.ones((3, 2)))])
    with pytest.raises(ValueError):
        design_robust_gain([(H, G)], margin=0.0)
    with pytest.raises(ValueError):
        design_robust_gain([])


# --------------------------------------------------------------------------- audit


@pytest.mark.parametrize("plane", ["vertical", "horizontal"])
def test_printed_gain_is_nominal_formula(plane):
    data = PLANES[plane]
    audit = audit_printed_design(data["P"], data["Q"], data["R"], data["K"], nominal(plane),
                                 printed_vertices(plane), cascade=(plane == "horizontal"))
    assert rel(audit["K_recomputed"], data["K"]) < 1e-3
    # ... and not the vertex formula K_i = R^-1 G_i^T P of the printed (53).
    vertex_gains = [np.linalg.solve(data["R"], G[None, :] @ data["P"]).ravel() for _, G in printed_vertices(plane)]
    assert min(rel(K, data["K"]) for K in vertex_gains) > 1e-2
    assert audit["K"] == [float(k) for k in data["K"]]
    expected_keys = {"K", "K_recomputed", "P_eigenvalues", "common_lyapunov", "closed_loop_max_real"}
    if plane == "horizontal":
        expected_keys.add("cascade_stable_K_psi_range")
    assert set(audit) == expected_keys
    json.dumps(audit)


def test_vertical_audit():
    data = paper.VERTICAL
    audit = audit_printed_design(data["P"], data["Q"], data["R"], data["K"], nominal("vertical"),
                                 printed_vertices("vertical"))
    np.testing.assert_allclose(audit["P_eigenvalues"], [850.96, 1909.97, 4592.77], rtol=1e-5)
    assert audit["common_lyapunov"] is True
    assert audit["closed_loop_max_real"]["nominal"] == pytest.approx(-0.15452, abs=1e-4)
    assert max(audit["closed_loop_max_real"]["vertices"]) < -0.15
    # Printed P with printed Q, R is not a guaranteed-cost certificate (Q enters nothing).
    assert min(guaranteed_cost_violation(data["P"], data["Q"], data["R"], data["K"],
                                         printed_vertices("vertical"))) > 0


def test_horizontal_audit_finds_unstable_inner_loop():
    data = paper.HORIZONTAL
    H, G = nominal("horizontal")
    audit = audit_printed_design(data["P"], data["Q"], data["R"], data["K"], (H, G),
                                 printed_vertices("horizontal"), cascade=True)
    # Printed P is indefinite beyond rounding: det of the printed 4-decimal block is < 0.
    assert np.linalg.det(data["P"] / 1e-8) == pytest.approx(0.0761 * 0.5006 - 0.1966**2, rel=1e-9)
    assert audit["P_eigenvalues"][0] < 0 < audit["P_eigenvalues"][1]
    assert audit["common_lyapunov"] is False
    closed = H - np.outer(G, data["K"])
    assert np.linalg.det(closed) < 0  # a real eigenvalue in the right half plane
    assert audit["closed_loop_max_real"]["nominal"] == pytest.approx(0.15027, abs=1e-4)
    assert min(audit["closed_loop_max_real"]["vertices"]) > 0.14
    lo, hi = audit["cascade_stable_K_psi_range"]
    assert lo == pytest.approx(0.2257, abs=1e-3) and hi == math.inf


def test_printed_inequality_sign_is_reversed():
    """Correction 1: the printed P satisfies (52) with >= 0, not the printed <= 0."""
    data = paper.VERTICAL
    P, R = data["P"], data["R"][0, 0]
    for H, G in printed_vertices("vertical"):
        M = -H.T @ P - P @ H + 2.0 / R * P @ np.outer(G, G) @ P
        assert np.linalg.eigvalsh(M).min() > 0


def test_cascade_range_against_eigenvalues():
    data = paper.HORIZONTAL
    H, G = nominal("horizontal")
    K = data["K"]
    lo, hi = cascade_stable_yaw_gain_range(H, G, K)
    assert hi == math.inf

    def max_real(k_psi):
        A = np.zeros((3, 3))
        A[:2, :2] = H - np.outer(G, K)
        A[:2, 2] = -G * K[1] * k_psi
        A[2, 1] = 1.0
        return np.linalg.eigvals(A).real.max()

    assert max_real(lo * 0.99) > 0 > max_real(lo * 1.01)
    assert all(max_real(k) < 0 for k in (1.0, 10.0, 1e3))


def test_cascade_range_finite_and_empty():
    finite = cascade_stable_yaw_gain_range(np.array([[-0.14, 0.03], [-1.43, 0.33]]), np.array([-0.65, 0.86]),
                                           np.array([-0.13, 0.67]))
    assert finite[0] == 0.0 and finite[1] == pytest.approx(0.72845, abs=1e-4)
    assert cascade_stable_yaw_gain_range(np.array([[0.36, 0.29], [0.03, 0.55]]), np.array([-0.74, -0.16]),
                                         np.array([-0.48, 0.6])) is None
    with pytest.raises(ValueError):
        cascade_stable_yaw_gain_range(np.eye(3), np.ones(3), np.ones(3))


def test_certify_matches_direct_computation():
    data = paper.VERTICAL
    certificate = certify(data["K"], data["P"], printed_vertices("vertical"))
    H, G = printed_vertices("vertical")[0]
    A = H - np.outer(G, data["K"])
    assert certificate.lyapunov_max_eig[0] == pytest.approx(
        np.linalg.eigvalsh(A.T @ data["P"] + data["P"] @ A).max(), rel=1e-12)
    assert certificate.valid


# --------------------------------------------------------------------------- margins


def test_max_feasible_uncertainty_brackets_feasibility():
    vertices_at = stand_in_vertices_at("horizontal")
    margin = max_feasible_uncertainty(vertices_at, upper=1000.0, step=25.0, tol=0.1)
    assert 200.0 < margin < 300.0
    assert is_quadratically_stabilizable(vertices_at(margin - 0.5), nominal("horizontal"))
    assert not is_quadratically_stabilizable(vertices_at(margin + 0.5), nominal("horizontal"))
    cvx = max_feasible_uncertainty(vertices_at, backend="cvxpy", upper=1000.0, step=25.0, tol=0.1)
    assert cvx == pytest.approx(margin, abs=0.2)


def test_paper_gain_max_uncertainty():
    vertices_at = stand_in_vertices_at("vertical")
    K = paper.VERTICAL["K"]
    margin = paper_gain_max_uncertainty(K, vertices_at, upper=1000.0, step=10.0, tol=0.01)

    def all_hurwitz(p):
        return all(np.linalg.eigvals(H - np.outer(G, K)).real.max() < 0 for H, G in vertices_at(p))

    assert all_hurwitz(margin - 0.02) and not all_hurwitz(margin + 0.02)
    assert margin > paper.UNCERTAINTY_PERCENT
    # Horizontal: the printed gain does not even stabilise the nominal (v, r) loop.
    assert paper_gain_max_uncertainty(paper.HORIZONTAL["K"], stand_in_vertices_at("horizontal")) is None


def test_margin_capped_by_model_domain():
    inner = stand_in_vertices_at("vertical")

    def vertices_at(percent):
        if percent >= 50.0:
            raise ValueError("added mass changes sign")
        return inner(percent)

    with pytest.warns(UncertaintyCapWarning):
        margin = paper_gain_max_uncertainty(paper.VERTICAL["K"], vertices_at, upper=100.0, step=10.0, tol=0.01)
    assert 49.9 < margin < 50.0


# --------------------------------------------------------------------------- study entry point


def test_synthesis_section_shape():
    plane = "horizontal"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UncertaintyCapWarning)
        section = synthesis_section(plane, printed_vertices(plane), nominal(plane), stand_in_vertices_at(plane),
                                    printed=paper.HORIZONTAL)
    assert set(section) == {"drake", "cvxpy", "paper", "max_uncertainty_percent",
                            "paper_gain_max_uncertainty_percent"}
    assert rel(section["drake"]["K"], section["cvxpy"]["K"]) <= 1e-3
    assert section["paper_gain_max_uncertainty_percent"] is None
    assert section["max_uncertainty_percent"] == pytest.approx(100.0)  # still feasible at the bound
    json.dumps(section)  # "Infinity" for the unbounded cascade range


def test_benchmark_helper_times_the_design_it_names(monkeypatch):
    """time_sdp returns the median of the designs' own ``seconds`` on the named stack.

    No wall time is compared here: the stacks' speeds (and their ratio) are
    keys of ``python -m study.benchmark``.
    """
    bench = importlib.import_module("study.bench.synthesis")
    calls = []
    seconds = iter([9.0, 0.3, 0.1, 0.2])  # warm-up, then three timed designs

    def fake_design(vertices, nominal, *, weights, backend, solver):
        calls.append((len(vertices), weights, backend, solver))
        return types.SimpleNamespace(seconds=next(seconds))

    monkeypatch.setattr(bench, "design_robust_gain", fake_design)
    assert bench.time_sdp("cvxpy", repeats=3) == 0.2
    assert calls == [(4, VERTICAL_WEIGHTS, "cvxpy", "clarabel")] * 4
    with pytest.raises(ValueError, match="repeats"):
        bench.time_sdp("drake", repeats=0)


# --------------------------------------------------------------------------- solver-level checks
#
# In the style of cvxpy's ``cvxpy/tests/solver_test_helpers.py``: for every
# LMI design (plane x variant) on both stacks, check the solved program itself
# rather than our certificate: primal feasibility of every constraint, dual
# variables in the dual cone (the PSD cone is self-dual), complementary
# slackness, stationarity of the Lagrangian, and the objective against the
# other stack.  Tolerances (Clarabel, default settings):

PRIMAL_TOL = 1e-8     # min eigenvalue of each PSD slack, absolute (the margin eps = 1e-6 is inside the slack)
DUAL_CONE_TOL = 1e-8  # min eigenvalue of each dual matrix, relative to max(1, ||dual||_2)
COMPLEMENTARITY_TOL = 1e-7  # |tr(dual @ slack)|, relative to max(1, |objective|) (Clarabel's gap tolerance is 1e-8)
STATIONARITY_TOL = 1e-6     # max_k |c_k - sum_j tr(F_k^j dual_j)|, relative to max(1, ||c||)
OBJECTIVE_RTOL = 1e-6       # Drake vs cvxpy optimal value
DESIGN_KEYS = [(plane, variant) for plane in ("vertical", "horizontal") for variant in ("optimal", "structured")]


@pytest.fixture(scope="module")
def programs():
    return {(plane, backend, variant): synthesis.design_program(
                printed_vertices(plane), nominal(plane), weights=WEIGHTS[plane], variant=variant, backend=backend)
            for plane, variant in DESIGN_KEYS for backend in ("drake", "cvxpy")}


def vertex_lmi(plane, X, Y, H, G):
    """M_i of the module docstring, written out again from (X, Y) and the plane's weights."""
    weights = WEIGHTS[plane]
    n = X.shape[0]
    G = np.reshape(G, (n, 1))
    Qh, Rh = np.sqrt(weights.Q), np.sqrt(weights.R)
    return np.block([[H @ X + X @ H.T - G @ Y - Y.T @ G.T, X @ Qh, Y.T @ Rh],
                     [Qh @ X, -np.eye(n), np.zeros((n, 1))],
                     [Rh @ Y, np.zeros((1, n)), -np.eye(1)]])


@pytest.mark.parametrize("backend", ["drake", "cvxpy"])
@pytest.mark.parametrize("plane,variant", DESIGN_KEYS)
def test_program_is_the_design(programs, designs, plane, variant, backend):
    """The accessor solves the very program of design_robust_gain: same K, P bit for bit, on the named stack."""
    program, design = programs[plane, backend, variant], designs[plane, backend, variant]
    assert program.ok and program.backend == design.backend == backend
    np.testing.assert_array_equal(program.K, design.K)
    np.testing.assert_array_equal(program.P, design.P)
    assert program.labels == ("X >= eps I", "vertex 0", "vertex 1", "vertex 2", "vertex 3", "gram")
    assert len(program.slacks) == len(program.duals) == len(program.constraints) == 6
    expected_type = "MathematicalProgram" if backend == "drake" else "Problem"
    assert type(program.program).__name__ == expected_type


@pytest.mark.parametrize("backend", ["drake", "cvxpy"])
@pytest.mark.parametrize("plane,variant", DESIGN_KEYS)
def test_primal_feasibility(programs, plane, variant, backend):
    """Every vertex inequality M_i <= -eps I, X >= eps I and [[Z, I], [I, X]] >= 0, recomputed here."""
    program = programs[plane, backend, variant]
    X, Y, Z = program.X, program.Y, program.Z
    eps = 1e-6
    np.testing.assert_allclose(X, X.T, atol=1e-12)
    assert np.linalg.eigvalsh(X).min() >= eps - PRIMAL_TOL
    for i, (H, G) in enumerate(printed_vertices(plane)):
        M = vertex_lmi(plane, X, Y, H, G)
        assert np.linalg.eigvalsh(0.5 * (M + M.T)).max() <= -eps + PRIMAL_TOL, f"vertex {i}"
        np.testing.assert_allclose(program.slacks[1 + i], -M - eps * np.eye(M.shape[0]), atol=1e-9)
    n = X.shape[0]
    gram = np.block([[Z, np.eye(n)], [np.eye(n), X]])
    assert np.linalg.eigvalsh(0.5 * (gram + gram.T)).min() >= -PRIMAL_TOL
    if variant == "structured":  # Y = rho G_0^T with rho > 0
        G0 = nominal(plane)[1]
        rho = float(Y[0] @ G0 / (G0 @ G0))
        assert rho > 0
        np.testing.assert_allclose(Y[0], rho * G0, rtol=1e-12, atol=1e-15)
    for label, slack in zip(program.labels, program.slacks):
        assert np.linalg.eigvalsh(0.5 * (slack + slack.T)).min() >= -PRIMAL_TOL, label


@pytest.mark.parametrize("backend", ["drake", "cvxpy"])
@pytest.mark.parametrize("plane,variant", DESIGN_KEYS)
def test_duals_in_the_dual_cone(programs, plane, variant, backend):
    """The dual of a PSD constraint is PSD (the cone is self-dual); at least one is nonzero."""
    program = programs[plane, backend, variant]
    for label, dual, slack in zip(program.labels, program.duals, program.slacks):
        assert dual.shape == slack.shape, label
        np.testing.assert_allclose(dual, dual.T, atol=1e-12, err_msg=label)
        assert np.linalg.eigvalsh(dual).min() >= -DUAL_CONE_TOL * max(1.0, np.linalg.norm(dual, 2)), label
    # The cost tr Z is bounded below only through the Gram block: its dual is the multiplier.
    assert np.linalg.norm(program.duals[-1]) > 0.1


@pytest.mark.parametrize("backend", ["drake", "cvxpy"])
@pytest.mark.parametrize("plane,variant", DESIGN_KEYS)
def test_complementary_slackness(programs, plane, variant, backend):
    """trace(dual_j @ slack_j) = 0 for every PSD constraint."""
    program = programs[plane, backend, variant]
    for label, dual, slack in zip(program.labels, program.duals, program.slacks):
        assert abs(np.trace(dual @ slack)) <= COMPLEMENTARITY_TOL * max(1.0, abs(program.objective)), label
    # Their sum is the duality gap.
    gap = sum(np.trace(dual @ slack) for dual, slack in zip(program.duals, program.slacks))
    assert abs(gap) <= COMPLEMENTARITY_TOL * max(1.0, abs(program.objective))


@pytest.mark.parametrize("backend", ["drake", "cvxpy"])
@pytest.mark.parametrize("plane,variant", DESIGN_KEYS)
def test_lagrangian_is_stationary(programs, plane, variant, backend):
    """c_k = sum_j tr(F_k^j dual_j): the duals of *either* stack against Drake's coefficient maps.

    The cvxpy constraints are written independently (modelling language), so
    their duals satisfying the Drake program's dual equations ties the two
    formulations together constraint by constraint.
    """
    drake = programs[plane, "drake", variant]
    duals = programs[plane, backend, variant].duals
    gradient = np.array([sum(np.trace(F[k + 1] @ dual) for F, dual in zip(drake.lmi_coefficients, duals))
                         for k in range(drake.cost.size)])
    assert np.abs(gradient - drake.cost).max() <= STATIONARITY_TOL * max(1.0, np.linalg.norm(drake.cost))


@pytest.mark.parametrize("plane,variant", DESIGN_KEYS)
def test_objective_equal_across_stacks(programs, designs, plane, variant):
    drake, cvx = programs[plane, "drake", variant], programs[plane, "cvxpy", variant]
    assert drake.objective == pytest.approx(cvx.objective, rel=OBJECTIVE_RTOL)
    for program in (drake, cvx):
        assert program.objective == pytest.approx(np.trace(program.Z), rel=1e-9)
        assert program.objective == pytest.approx(designs[plane, program.backend, variant].cost_bound, rel=1e-12)
    # Weak duality closes: the dual objective -sum_j tr(F_0^j dual_j) equals the primal one.
    dual_objective = -sum(np.trace(F[0] @ dual) for F, dual in zip(drake.lmi_coefficients, drake.duals))
    assert dual_objective == pytest.approx(drake.objective, rel=1e-6)


def test_design_path_runs_on_the_named_stack(monkeypatch):
    """backend="drake" solves with Drake, backend="cvxpy" with cvxpy (the two are never swapped)."""
    H, G = nominal("vertical")
    calls = []
    real = {"drake": synthesis_backends._drake_run, "cvxpy": synthesis_backends._cvxpy_solve}
    monkeypatch.setattr(synthesis_backends, "_drake_run", lambda *a: calls.append("drake") or real["drake"](*a))
    monkeypatch.setattr(synthesis_backends, "_cvxpy_solve", lambda *a: calls.append("cvxpy") or real["cvxpy"](*a))
    for backend in ("drake", "cvxpy"):
        calls.clear()
        design = design_robust_gain([(H, G)], weights=VERTICAL_WEIGHTS, backend=backend)
        assert calls == [backend] and design.backend == backend


def test_proposed_gains_are_the_design_and_cached_as_fresh_arrays():
    """proposed_gains() is design_robust_gain on each plane's ±10 % polytope with the default weights,
    bit for bit; a repeat call is served from the cache with new arrays, so a caller who changes the
    returned K changes nobody else's."""
    from aurv_drake.design.gains import proposed_gains
    from aurv_drake.design.linearization import polytope_vertices

    first = proposed_gains()
    for plane in ("vertical", "horizontal"):
        design = synthesis.design_robust_gain(polytope_vertices(plane, 10.0), weights=synthesis.default_weights(plane))
        assert first[plane].shape == np.shape(design.K)
        np.testing.assert_array_equal(first[plane], np.asarray(design.K, dtype=float))
    expected = {plane: K.copy() for plane, K in first.items()}
    first["vertical"][:] = 0.0
    second = proposed_gains()
    for plane in ("vertical", "horizontal"):
        np.testing.assert_array_equal(second[plane], expected[plane])
        assert second[plane] is not first[plane]
