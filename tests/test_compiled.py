"""The Diagram is the model: readable, fast (compiled C++) and batch (compiled numpy) paths agree.

Every scenario's loop is built once as a Drake Diagram; the fast and batch
paths are compiled from it (``ToSymbolic()``).  These tests check, on every
scenario and controller, including a user-written LeafSystem and Drake's
own ``PidController`` dropped into the loop, that

* the right-hand side and every logged output agree between the Diagram
  (``EvalTimeDerivatives`` / ``Eval`` in a Context), the compiled numpy
  batch and the compiled ``SymbolicVectorSystem``, to 1e-9;
* whole runs on Drake's Simulator agree between the readable and the fast
  path to 1e-6 in every series;
* a Monte Carlo draw changes the plant's coefficients through the parameter
  table, without rebuilding anything, with the same effect as building the
  loop with those coefficients.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from aurv_drake.model.anfsmc import anfsmc_controller_factory
from aurv_drake.fast.compiled import compile_loop, diagram_state_names, numpy_function
from aurv_drake.model.corrected import corrected_controllers, corrected_scenario
from aurv_drake.loops.diagrams import MakeCircle3DDiagram, gain_controllers, scenario_loop, wrap_controller
from aurv_drake.design.gains import paper_gains, proposed_gains
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.model.plant import COEFFICIENT_NAMES, coefficient_vector
from aurv_drake.loops.scenarios import (
    CircleScenario,
    DepthSineScenario,
    DepthStepsScenario,
    SplineScenario,
    YawStepsScenario,
)
from aurv_drake.simulation import simulate

SCENARIOS = {
    "fig5": DepthStepsScenario(duration_s=120.0),
    "fig6": DepthSineScenario(duration_s=120.0),
    "fig7": YawStepsScenario(duration_s=120.0),
    "fig8": SplineScenario(duration_s=120.0),
    "fig9": CircleScenario(duration_s=120.0),
}


@TemplateSystem.define("UserPD_")
def UserPD_(T):  # noqa: N802
    """A user's own controller: δ = -k_p (x_last - ref_last) - k_d x_0, in the controller interface."""

    class Impl(LeafSystem_[T]):
        def _construct(self, size: int, k_p: float, k_d: float, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._init = (size, k_p, k_d)
            self.DeclareNumericParameter(BasicVector_[T]([k_p, k_d]))
            self.DeclareVectorInputPort("plane_state", size)
            self.DeclareVectorInputPort("reference", size)
            self.DeclareVectorOutputPort("fin_command", 1, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._init, converter=converter)

        def _calc(self, context, output):
            k_p, k_d = context.get_numeric_parameter(0).CopyToVector()
            x = self.get_input_port(0).Eval(context)
            ref = self.get_input_port(1).Eval(context)
            output.SetFromVector(np.array([-k_p * (x[-1] - ref[-1]) - k_d * x[0]]))

    return Impl


def _pid_horizontal(K):
    """Drake's PidController as the horizontal inner loop: q = v, q̇ = r, so
    kp (0 - v) + kd (r_D - r) = -K (x - x_ref) for kp = K_v, kd = K_r (ki = 0; its
    integral state is carried along)."""
    pid = PidController(kp=[float(K[0])], ki=[0.0], kd=[float(K[1])])
    return wrap_controller(pid, plane_state="estimated_state", reference="desired_state", fin_command="control")


def _controllers():
    proposed = proposed_gains()
    # The user's law keeps the proposed gain's last and first entries (the vertical drops the q term).
    user = {plane: (lambda plane, K=proposed[plane]: UserPD_[None](K.size, float(K[-1]), float(K[0])))
            for plane in ("vertical", "horizontal")}
    pid = {"vertical": gain_controllers(proposed), "horizontal": lambda plane: _pid_horizontal(proposed["horizontal"])}
    return {"proposed": gain_controllers(proposed), "paper_gain": gain_controllers(paper_gains()),
            "corrected": corrected_controllers(proposed), "anfsmc": anfsmc_controller_factory(),
            "user_leaf_system": user, "pid_controller": pid}


CONTROLLERS = _controllers()


def _loop(scenario_key, controller_key, **kwargs):
    scenario = SCENARIOS[scenario_key]
    if controller_key == "corrected":
        scenario = corrected_scenario(scenario)
    return scenario_loop(scenario, CONTROLLERS[controller_key], **kwargs)


def _sample_states(compiled, count=6, seed=0):
    rng = np.random.default_rng(seed)
    x0 = compiled.initial_state
    return x0[:, None] + 0.05 * rng.standard_normal((x0.size, count)) * np.maximum(1.0, np.abs(x0))[:, None]


@pytest.mark.parametrize("controller_key", list(CONTROLLERS))
@pytest.mark.parametrize("scenario_key", list(SCENARIOS))
def test_diagram_compiled_batch_and_cpp_paths_agree(scenario_key, controller_key):
    loop = _loop(scenario_key, controller_key)
    compiled = compile_loop(loop)
    diagram = loop.diagram
    context = diagram.CreateDefaultContext()
    assert np.array_equal(context.get_continuous_state_vector().CopyToVector(), compiled.initial_state)
    states = _sample_states(compiled)
    times = np.array([0.0, 3.0, 17.5, 42.0, 60.0, 99.0])
    batch_rhs = np.stack([compiled.rhs(t, states[:, [k]])[:, 0] for k, t in enumerate(times)], axis=1)
    batch_outputs = compiled.outputs(times, states)
    cpp = compiled.symbolic_system()
    cpp_context = cpp.CreateDefaultContext()
    for k, t in enumerate(times):
        context.SetTime(t)
        context.SetContinuousState(states[:, k])
        readable = diagram.EvalTimeDerivatives(context).CopyToVector()
        np.testing.assert_allclose(batch_rhs[:, k], readable, rtol=1e-9, atol=1e-12)
        cpp_context.SetTime(t)
        cpp_context.SetContinuousState(states[:, k])
        np.testing.assert_allclose(cpp.EvalTimeDerivatives(cpp_context).CopyToVector(), readable,
                                   rtol=1e-9, atol=1e-12)
        for port in loop.logged_ports:
            value = loop.output_port(port).Eval(loop.systems[port.split(".")[0]].GetMyContextFromRoot(context))
            np.testing.assert_allclose(batch_outputs[port][:, k], value, rtol=1e-9, atol=1e-12, err_msg=port)


@pytest.mark.parametrize("controller_key", ["proposed", "anfsmc", "user_leaf_system", "pid_controller"])
@pytest.mark.parametrize("scenario_key", ["fig5", "fig8", "fig9"])
def test_readable_and_fast_runs_agree(scenario_key, controller_key):
    """Our RK3 (fast path) and Drake's RK3 (readable Diagram) with a tight error control (1e-7) agree to
    1e-6 in every state and output; the fin commands to 1e-5, since ANFSMC's high switching gain
    multiplies a 1e-7 state difference (1.6e-6 rad measured on Fig. 8).  The first 30 s: the first
    depth step or turn and the guidance's approach to the path."""
    scenario = SCENARIOS[scenario_key]
    scenario = replace(scenario, duration_s=30.0,
                       integrator=replace(scenario.integrator, target_accuracy=1e-7))
    fast = simulate(scenario, CONTROLLERS[controller_key], fast=True, check=False)
    readable = simulate(scenario, CONTROLLERS[controller_key], fast=False, check=False)
    np.testing.assert_array_equal(fast.time, readable.time)
    for name in fast.series:
        atol = 1e-5 if name.endswith("_command") else 1e-6
        np.testing.assert_allclose(fast[name], readable[name], rtol=0, atol=atol, err_msg=name)


def test_pid_controller_reproduces_the_state_feedback():
    """Drake's PidController with kp = K_v, kd = K_r is the horizontal state feedback (ki = 0).  The two
    loops are the same equations written differently, so the error control picks different steps: they
    agree to the integration error (1.5e-6 m measured at accuracy 1e-5; bound 1e-5)."""
    proposed = simulate(SCENARIOS["fig9"], CONTROLLERS["proposed"])
    pid = simulate(SCENARIOS["fig9"], CONTROLLERS["pid_controller"])
    for name in ("cross_track_error", "depth", "rudder_angle"):
        np.testing.assert_allclose(pid[name], proposed[name], rtol=0, atol=1e-5, err_msg=name)


def test_circle_diagram_with_no_arguments_is_the_fig9_mission():
    diagram, systems = MakeCircle3DDiagram()
    assert diagram.get_name() == "fig9_circle_3d"
    ours = {type(s).__name__.split("_")[0] for s in diagram.GetSystems() if type(s).__module__.startswith("aurv_drake")}
    assert ours == {"SerretFrenetGuidance", "DepthBackstepping", "StateFeedback", "FinServo",
                    "YawBackstepping", "StateSelector", "Vehicle3D"}
    # The constant depth command is Drake's own source.
    assert type(systems["depth_reference"]).__name__ == "ConstantVectorSource"
    vehicle_context = systems["vehicle"].GetMyContextFromRoot(diagram.CreateDefaultContext())
    np.testing.assert_array_equal(vehicle_context.get_numeric_parameter(0).CopyToVector(),
                                  coefficient_vector(InfanteParameters()))
    np.testing.assert_array_equal(systems["horizontal_controller"].GetMyContextFromRoot(
        diagram.CreateDefaultContext()).get_numeric_parameter(0).CopyToVector(), proposed_gains()["horizontal"])
    # Under the paper's ideal fins the actuators are Drake's own Saturation.
    from aurv_drake.model.controllers import IDEAL_FINS

    ideal, ideal_systems = MakeCircle3DDiagram(scenario=CircleScenario(fins=IDEAL_FINS))
    servo = ideal_systems["stern_servo"]
    assert [type(s).__name__ for s in servo.GetSystems()] == ["Saturation"]


def test_a_draw_changes_context_parameters_without_rebuilding():
    """Batch columns with scaled coefficients = loops built with those coefficients."""
    scenario = SCENARIOS["fig9"]
    loop = scenario_loop(scenario, CONTROLLERS["proposed"])
    compiled = compile_loop(loop, vary=("vehicle",))
    rows = compiled.parameter_slices["vehicle"]
    assert compiled.parameter_names[rows.start] == "vehicle." + COEFFICIENT_NAMES[0]
    draws = [InfanteParameters().scaled(Zwdot=1.1, Mw=0.8), InfanteParameters().scaled(Nr=1.2, Yds=0.9)]
    table = np.repeat(compiled.parameter_defaults[:, None], len(draws), axis=1)
    for k, p in enumerate(draws):
        table[rows.start:rows.start + len(COEFFICIENT_NAMES), k] = coefficient_vector(p)
    states = _sample_states(compiled, count=len(draws))
    batch = compiled.rhs(5.0, states, table)
    for k, p in enumerate(draws):
        rebuilt = compile_loop(scenario_loop(scenario, CONTROLLERS["proposed"], p))
        np.testing.assert_allclose(batch[:, k], rebuilt.rhs(5.0, states[:, [k]])[:, 0], rtol=1e-12, atol=1e-14)
        # and the same through the readable Diagram's Context parameters
        context = loop.diagram.CreateDefaultContext()
        vehicle = loop.systems["vehicle"].GetMyMutableContextFromRoot(context)
        vehicle.get_mutable_numeric_parameter(0).SetFromVector(coefficient_vector(p))
        context.SetTime(5.0)
        context.SetContinuousState(states[:, k])
        np.testing.assert_allclose(batch[:, k], loop.diagram.EvalTimeDerivatives(context).CopyToVector(),
                                   rtol=1e-9, atol=1e-12)


def test_state_names_follow_the_context_order():
    loop = _loop("fig9", "anfsmc")
    names = diagram_state_names(loop.diagram)
    context = loop.diagram.CreateDefaultContext()
    assert len(names) == context.num_continuous_states()
    vehicle = loop.systems["vehicle"].GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    start = names.index("vehicle.w")
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector()[start:start + 9], vehicle)
    assert names[start + 8] == "vehicle.z"


def test_numpy_function_matches_drake_evaluation_on_every_kind():
    from pydrake.symbolic import Variable, abs as dabs, atan2, if_then_else, max as dmax, min as dmin, sqrt, tanh

    x, y = Variable("x"), Variable("y")
    expressions = [3 * x * y * y + 2.0, x / y, if_then_else(x < y, x, y), dmin(x, y) + dmax(x, 2 * y),
                   atan2(x, y) * tanh(x) + dabs(y) + sqrt(dabs(x) + 1.0), (x * x + y) ** 2.5]
    function = numpy_function(expressions, {"x": [x], "y": [y]})
    xs, ys = np.array([[0.3, -1.2, 2.0]]), np.array([[1.5, 0.7, 2.0]])
    values = function(x=xs, y=ys)
    for k in range(3):
        environment = {x: xs[0, k], y: ys[0, k]}
        for e, v in zip(expressions, values):
            assert np.broadcast_to(v, (1, 3))[0, k] == pytest.approx(e.Evaluate(environment), rel=1e-14, abs=1e-15)
