"""Plant systems, parameters and linearization against the paper (Section 5)."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, FirstOrderTaylorApproximation

from aurv_drake.fast.compiled import compile_loop
from aurv_drake.loops.diagrams import ScenarioLoop
from aurv_drake.design.linearization import UNCERTAIN_COEFFICIENTS, VERTEX_ORDER, linearize_plane, polytope_vertices
from aurv_drake.model.parameters import InfanteParameters, split_quadratic_damping
from aurv_drake.model.plant import (COEFFICIENT_NAMES, COEFFICIENTS_PARAMETER, SPEED_PARAMETER, MakeHorizontalPlant,
                              MakeVehicle3D, MakeVerticalPlant, VerticalPlant, coefficient_vector)
from aurv_drake.model import paper
from study.paper import identify

TOL = 1e-4  # issue 2: every printed entry to within 1e-4
P = InfanteParameters()


def _derivatives(system, state, *inputs):
    context = system.CreateDefaultContext()
    context.SetContinuousState(state)
    for i, value in enumerate(inputs):
        system.get_input_port(i).FixValue(context, [value])
    return system.EvalTimeDerivatives(context).CopyToVector()


# ---------------------------------------------------------------- ports
def test_port_names_and_sizes():
    v, h, d = MakeVerticalPlant(), MakeHorizontalPlant(), MakeVehicle3D()
    assert v.get_input_port(0).get_name() == "stern_angle" and v.get_input_port(0).size() == 1
    assert v.GetOutputPort("state").size() == 5
    assert h.get_input_port(0).get_name() == "rudder_angle"
    assert h.GetOutputPort("state").size() == 5
    assert d.GetInputPort("stern_angle").size() == 1 and d.GetInputPort("rudder_angle").size() == 1
    assert d.GetOutputPort("position").size() == 3 and d.GetOutputPort("attitude").size() == 3
    assert d.num_continuous_states() == 9


# ---------------------------------------------------------- derivatives
def test_vertical_derivatives_by_hand():
    w, q, th, ds, u = 0.2, -0.05, 0.1, 0.1, 2.0
    xdot = _derivatives(MakeVerticalPlant(), [w, q, th, 3.0, 7.0], ds)
    w_dot = (P.weight_minus_buoyancy * math.cos(th) + P.Zw * u * w + P.Zq * u * q + P.mass * u * q
             + P.Zds * u**2 * ds) / (P.mass - P.Zwdot)
    q_dot = (P.zB_buoyancy * math.sin(th) + P.Mw * u * w + P.Mq * u * q + P.Mds * u**2 * ds) / (P.Iy - P.Mqdot)
    expected = [w_dot, q_dot, q, u * math.cos(th) + w * math.sin(th), -u * math.sin(th) + w * math.cos(th)]
    np.testing.assert_allclose(xdot, expected, rtol=1e-12)


def test_horizontal_derivatives_by_hand_with_quadratic_terms():
    params = split_quadratic_damping(P, 0.5)
    v, r, psi, dr, u = -0.3, 0.2, 0.7, -0.05, 2.0
    xdot = _derivatives(MakeHorizontalPlant(params), [v, r, psi, 0.0, 0.0], dr)
    p = params
    v_dot = (p.Yrr * r * abs(r) + p.Yvv * v * abs(v) + p.Yr * u * r + p.Yv * u * v - p.mass * u * r
             + p.Yds * u**2 * dr) / (p.mass - p.Yvdot)
    r_dot = (p.Nv * u * v + p.Nr * u * r + p.Nrr * r * abs(r) + p.Nvv * v * abs(v)
             + p.Nds * u**2 * dr) / (p.Iz - p.Nrdot)
    expected = [v_dot, r_dot, r, u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi)]
    np.testing.assert_allclose(xdot, expected, rtol=1e-12)


def test_vehicle_reduces_to_each_plane():
    vehicle = MakeVehicle3D()
    # Vertical motion only (psi = 0, v = r = 0): same as the vertical plant.
    x3 = _derivatives(vehicle, [0.2, -0.05, 0.1, 0, 0, 0, 1, 2, 3], 0.1, 0.0)
    xv = _derivatives(MakeVerticalPlant(), [0.2, -0.05, 0.1, 1, 3], 0.1)
    np.testing.assert_allclose(x3[[0, 1, 2, 6, 8]], xv[[0, 1, 2, 3, 4]], rtol=1e-12)
    # Horizontal motion only (theta = 0, w = q = 0) up to the heave restoring force.
    x3 = _derivatives(vehicle, [0, 0, 0, -0.3, 0.2, 0.7, 1, 2, 3], 0.0, -0.05)
    xh = _derivatives(MakeHorizontalPlant(), [-0.3, 0.2, 0.7, 1, 2], -0.05)
    np.testing.assert_allclose(x3[[3, 4, 5, 6, 7]], xh[[0, 1, 2, 3, 4]], rtol=1e-12)


def test_current_input_adds_to_kinematics():
    vehicle = MakeVehicle3D(with_current=True)
    context = vehicle.CreateDefaultContext()
    context.SetContinuousState([0.0] * 9)
    vehicle.GetInputPort("stern_angle").FixValue(context, [0.0])
    vehicle.GetInputPort("rudder_angle").FixValue(context, [0.0])
    vehicle.GetInputPort("current").FixValue(context, [0.1, -0.2, 0.05])
    xdot = vehicle.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(xdot[6:9], [2.1, -0.2, 0.05], atol=1e-14)


# ---------------------------------------------------------- conversion
@pytest.mark.parametrize("make", [MakeVerticalPlant, MakeHorizontalPlant, MakeVehicle3D])
def test_scalar_conversion(make):
    system = make()
    ad, sym = system.ToAutoDiffXd(), system.ToSymbolic()
    context = ad.CreateDefaultContext()
    n = system.num_continuous_states()
    context.SetContinuousState([AutoDiffXd(0.1, np.eye(n)[i]) for i in range(n)])
    for i in range(system.num_input_ports()):
        ad.get_input_port(i).FixValue(context, [AutoDiffXd(0.0)] * system.get_input_port(i).size())
    derivative = ad.EvalTimeDerivatives(context).CopyToVector()
    assert all(np.isfinite(d.value()) for d in derivative)
    sym_context = sym.CreateDefaultContext()
    assert isinstance(sym_context.get_continuous_state_vector().GetAtIndex(0), Expression)


def test_symbolic_fast_path_matches_leaf_system():
    # The plant driven by a constant stern angle, compiled like a scenario loop (ToSymbolic of the Diagram).
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("vertical_plant", VerticalPlant())
    stern = builder.AddNamedSystem("stern", ConstantVectorSource([0.1]))
    builder.Connect(stern.get_output_port(0), plant.GetInputPort("stern_angle"))
    diagram = builder.Build()
    loop = ScenarioLoop(None, diagram, {"vertical_plant": plant, "stern": stern},
                        {"depth": ("vertical_plant.state", 4)})
    compiled = compile_loop(loop)
    assert compiled.state_names == tuple(f"vertical_plant.{n}" for n in ("w", "q", "theta", "x", "z"))
    system = compiled.symbolic_system()
    context = system.CreateDefaultContext()
    state = [0.2, -0.05, 0.1, 3.0, 7.0]
    context.SetContinuousState(state)
    fast = system.EvalTimeDerivatives(context).CopyToVector()
    expected = _derivatives(MakeVerticalPlant(), state, 0.1)
    np.testing.assert_allclose(fast, expected, rtol=1e-13)
    np.testing.assert_allclose(compiled.rhs(0.0, np.array(state)), expected, rtol=1e-13)


# ---------------------------------------------------------- parameters in the Context
def test_coefficients_are_context_parameters():
    plant = MakeVerticalPlant()
    context = plant.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_numeric_parameter(COEFFICIENTS_PARAMETER).CopyToVector(),
                                  coefficient_vector(P))
    assert context.get_numeric_parameter(SPEED_PARAMETER).CopyToVector().tolist() == [2.0]
    w, q, th, ds, u = 0.2, -0.05, 0.1, 0.1, 2.0
    state = [w, q, th, 3.0, 7.0]
    context.SetContinuousState(state)
    plant.get_input_port(0).FixValue(context, [ds])
    before = plant.EvalTimeDerivatives(context).CopyToVector()
    # Z_w -> 2 Z_w in the Context: by eq. (8) only ẇ moves, by Z_w u w / (m - Zẇ).
    coefficients = coefficient_vector(P)
    coefficients[COEFFICIENT_NAMES.index("Zw")] *= 2.0
    context.get_mutable_numeric_parameter(COEFFICIENTS_PARAMETER).SetFromVector(coefficients)
    after = plant.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(after - before, [P.Zw * u * w / (P.mass - P.Zwdot), 0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(after, _derivatives(MakeVerticalPlant(P.replaced(Zw=2 * P.Zw)), state, ds),
                               rtol=1e-12)
    # The surge speed is a parameter too: u = 1 in the Context is the plant built with speed 1.
    context.get_mutable_numeric_parameter(SPEED_PARAMETER).SetFromVector([1.0])
    plant_u1 = MakeVerticalPlant(P.replaced(Zw=2 * P.Zw), speed=1.0)
    np.testing.assert_allclose(plant.EvalTimeDerivatives(context).CopyToVector(),
                               _derivatives(plant_u1, state, ds), rtol=1e-12)


@pytest.mark.parametrize("plane,printed", [("vertical", paper.VERTICAL), ("horizontal", paper.HORIZONTAL)])
def test_linearization_through_context_parameters_matches_paper(plane, printed):
    """One nominal plant; each vertex only sets the coefficients in the Context (no rebuild)."""
    plant = MakeVerticalPlant() if plane == "vertical" else MakeHorizontalPlant()
    n = len(printed["equilibrium"])
    context = plant.CreateDefaultContext()
    state = np.zeros(5)
    state[:n] = printed["equilibrium"]
    context.SetContinuousState(state)
    plant.get_input_port(0).FixValue(context, [0.0])
    names = UNCERTAIN_COEFFICIENTS[plane]
    for signs, expected in zip(VERTEX_ORDER[plane], printed["vertices"]):
        scaled = P.scaled({name: 1.0 + sign * paper.UNCERTAINTY_PERCENT / 100.0 for name, sign in zip(names, signs)})
        context.get_mutable_numeric_parameter(COEFFICIENTS_PARAMETER).SetFromVector(coefficient_vector(scaled))
        taylor = FirstOrderTaylorApproximation(plant, context, plant.get_input_port(0).get_index(),
                                               plant.get_output_port(0).get_index())
        H, G = np.array(taylor.A())[:n, :n], np.array(taylor.B())[:n, 0]
        assert max(np.max(np.abs(H - expected["H"])), np.max(np.abs(G - expected["G"]))) < TOL


# -------------------------------------------------------- linearization
def _max_error(model, printed):
    return max(np.max(np.abs(model.H - printed["H"])), np.max(np.abs(model.G - printed["G"])))


@pytest.mark.parametrize("plane,printed", [("vertical", paper.VERTICAL), ("horizontal", paper.HORIZONTAL)])
def test_nominal_linearization_matches_paper(plane, printed):
    model = linearize_plane(plane, operating_point=printed["equilibrium"], speed=paper.SURGE_SPEED)
    assert _max_error(model, printed) < TOL
    np.testing.assert_array_equal(model.C, printed["C"])


@pytest.mark.parametrize("plane,printed,table", [("vertical", paper.VERTICAL, paper.TABLE2),
                                                 ("horizontal", paper.HORIZONTAL, paper.TABLE3)])
def test_vertices_match_paper(plane, printed, table):
    vertices = polytope_vertices(plane, paper.UNCERTAINTY_PERCENT, operating_point=printed["equilibrium"])
    assert len(vertices) == 4
    for vertex, expected in zip(vertices, printed["vertices"]):
        assert _max_error(vertex, expected) < TOL
        for name, value in vertex.parameters.items():  # each vertex sits on a Table 2/3 bound
            assert min(abs(value - bound) for bound in table[name]) < 1e-9


def test_added_masses_are_table_midpoints():
    for table in (paper.TABLE2, paper.TABLE3):
        for name, (lo, hi) in table.items():
            assert getattr(P, name) == pytest.approx((lo + hi) / 2, abs=1e-9)


def test_identification_reproduces_printed_values():
    fitted = identify.identify()
    assert fitted["max_abs_residual"] < 0.7e-4
    for name, value in fitted["values"].items():  # the dataclass literals are the fit, rounded
        assert getattr(P, name) == pytest.approx(value, abs=max(0.01, 3 * fitted["std"][name]))


def test_quadratic_split_keeps_printed_jacobian():
    base = linearize_plane("horizontal")
    for fraction in (0.25, 1.0):
        split = linearize_plane("horizontal", split_quadratic_damping(P, fraction))
        np.testing.assert_allclose(split.H, base.H, atol=1e-12)


def test_linearization_away_from_point_is_finite_at_zero():
    model = linearize_plane("horizontal", split_quadratic_damping(P, 0.5), operating_point=(0.0, 0.0))
    assert np.all(np.isfinite(model.H))


# ----------------------------------------------------------- bad input
def test_unknown_coefficient_rejected():
    with pytest.raises(KeyError, match="Zwdott"):
        P.scaled(Zwdott=1.1)


def test_nan_rejected():
    with pytest.raises(ValueError, match="Zw must be finite"):
        P.replaced(Zw=float("nan"))
    with pytest.raises(ValueError, match="Mq"):
        P.scaled(Mq=float("inf"))


def test_negative_mass_rejected():
    with pytest.raises(ValueError, match=r"mass must be > 0"):
        P.replaced(mass=-1.0)


def test_positive_added_mass_rejected():
    with pytest.raises(ValueError, match="Zwdot"):
        P.scaled(Zwdot=-0.5)


def test_bad_plane_and_percent_rejected():
    with pytest.raises(ValueError, match="plane"):
        linearize_plane("diagonal")
    with pytest.raises(ValueError, match="percent"):
        polytope_vertices("vertical", -5)


def test_batch_parameters_validate_and_scale():
    batch = P.scaled(Zw=np.array([0.9, 1.0, 1.1]))
    np.testing.assert_allclose(batch.Zw, P.Zw * np.array([0.9, 1.0, 1.1]))
    with pytest.raises(ValueError, match="Zw"):
        P.scaled(Zw=np.array([1.0, np.nan]))
