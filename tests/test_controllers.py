"""Inner-loop state feedback, fin servo, selectors and the controller interface."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pydrake.symbolic import Expression, Variable
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.primitives import MatrixGain
from pydrake.systems.scalar_conversion import TemplateSystem

from aurv_drake.fast.compiled import numpy_function
from aurv_drake.model.controllers import (
    FIN_ASSUMPTIONS,
    FinLimits,
    StateFeedback,
    StateSelector,
    fin_actuator,
    plane_state_selector,
    vehicle_selector,
)
from aurv_drake.loops.diagrams import gain_controllers, resolve_controller
from aurv_drake.model.plant import VEHICLE_STATE
from aurv_drake.model import paper


def _context(system, x=None, **inputs):
    """A Context of ``system`` with ``inputs`` fixed on its named input ports (and the state ``x``, if given)."""
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        value = np.asarray(value)
        system.GetInputPort(name).FixValue(context, value if value.dtype == object else value.astype(float))
    if x is not None:
        context.SetContinuousState(np.asarray(x, dtype=float))
    return context


def _output(system, port, x=None, **inputs):
    return system.GetOutputPort(port).Eval(_context(system, x, **inputs))


# ---------------------------------------------------------------- state feedback
@pytest.mark.parametrize("plane, data", [("vertical", paper.VERTICAL), ("horizontal", paper.HORIZONTAL)])
def test_state_feedback_is_minus_K_times_the_error(plane, data):
    K = data["K"]
    system = StateFeedback(K, plane)
    n = K.size
    assert [(system.get_input_port(i).get_name(), system.get_input_port(i).size())
            for i in range(system.num_input_ports())] == [("plane_state", n), ("reference", n)]
    assert [(system.get_output_port(i).get_name(), system.get_output_port(i).size())
            for i in range(system.num_output_ports())] == [("fin_command", 1)]
    x = np.linspace(0.1, 0.3, n)
    ref = np.zeros(n)
    ref[-1] = 0.05
    out = _output(system, "fin_command", plane_state=x, reference=ref)
    assert out[0] == pytest.approx(float(-K @ (x - ref)))
    assert system.GetInputPort("plane_state").size() == n
    assert system.GetOutputPort("fin_command").size() == 1
    # K is numeric parameter 0 of the Context: changing it there changes the command.
    context = _context(system, plane_state=x, reference=ref)
    context.get_mutable_numeric_parameter(0).SetFromVector(2.0 * K)
    assert system.GetOutputPort("fin_command").Eval(context)[0] == pytest.approx(float(-2.0 * K @ (x - ref)))
    # The same law as Drake's MatrixGain with D = [-K, K] on the stacked inputs (class docstring).
    gain = MatrixGain(np.hstack([-K, K]).reshape(1, 2 * n))
    gain_context = gain.CreateDefaultContext()
    gain.get_input_port(0).FixValue(gain_context, np.concatenate([x, ref]))
    assert gain.get_output_port(0).Eval(gain_context)[0] == pytest.approx(out[0], rel=1e-14)


def test_state_feedback_batch_and_validation():
    K = np.array([0.5, -1.0])
    system = StateFeedback(K, "horizontal")
    x = np.random.default_rng(0).normal(size=(2, 7))
    # Batch: the symbolic system's output compiled to numpy (the batch path of aurv_drake.fast.compiled).
    symbolic = system.ToSymbolic()
    variables = [Variable(f"s{i}") for i in range(2)]
    command = _output(symbolic, "fin_command", plane_state=[Expression(v) for v in variables],
                      reference=[Expression(0.0)] * 2)[0]
    batch = numpy_function([command], {"s": variables})(s=x)[0]
    np.testing.assert_allclose(batch, -K @ x)
    context = _context(system, plane_state=x[:, 0], reference=[0.0, 0.0])
    for j in range(x.shape[1]):  # and column by column on the double system
        system.GetInputPort("plane_state").FixValue(context, x[:, j])
        assert system.GetOutputPort("fin_command").Eval(context)[0] == pytest.approx(float(-K @ x[:, j]))
    with pytest.raises(ValueError, match="needs 3 entries"):
        StateFeedback(K, "vertical")
    with pytest.raises(ValueError, match="finite"):
        StateFeedback([np.nan, 1.0], "horizontal")
    with pytest.raises(ValueError, match="plane"):
        StateFeedback(K, "sideways")


# ---------------------------------------------------------------- fin servo
def test_fin_limits_validation():
    assert FinLimits().max_angle_rad == 0.4
    for field in ("max_angle_rad", "max_rate_rad_s", "time_constant_s"):
        with pytest.raises(ValueError, match=f"FinLimits.{field}"):
            FinLimits(**{field: -1.0})
        with pytest.raises(ValueError, match=f"FinLimits.{field}"):
            FinLimits(**{field: math.inf})
    with pytest.raises(ValueError, match="π/2"):
        FinLimits(max_angle_rad=2.0)
    assert {r["item"] for r in FIN_ASSUMPTIONS} >= {"fin saturation |δs|, |δr|", "fin rate limit"}
    assert all(set(r) == {"item", "paper", "ours", "reason"} for r in FIN_ASSUMPTIONS)
    # Values: the records state the defaults the servo uses.
    by_item, limits = {r["item"]: r for r in FIN_ASSUMPTIONS}, FinLimits()
    assert by_item["fin saturation |δs|, |δr|"]["ours"].startswith(f"{limits.max_angle_rad} rad")
    assert by_item["fin rate limit"]["ours"].startswith(f"{limits.max_rate_rad_s} rad/s")
    assert f"τ = {limits.time_constant_s} s" in by_item["fin servo dynamics"]["ours"]
    assert by_item["fin saturation |δs|, |δr|"]["paper"] == "not stated"


def test_fin_servo_saturates_command_and_rate():
    limits = FinLimits(max_angle_rad=0.4, max_rate_rad_s=0.2, time_constant_s=0.5)
    system = fin_actuator("servo", limits)
    assert system.num_continuous_states() == 1 and not system.HasDirectFeedthrough(0, 0)

    def rate(delta, command):
        return system.EvalTimeDerivatives(_context(system, [delta], fin_command=[command])).CopyToVector()[0]

    assert rate(0.0, 0.05) == pytest.approx(0.1)     # linear: (0.05 - 0) / 0.5
    assert rate(0.0, 5.0) == pytest.approx(0.2)      # rate limit
    assert rate(0.39, 5.0) == pytest.approx(0.02)    # command clipped to 0.4: (0.4 - 0.39) / 0.5
    assert rate(0.4, 5.0) == pytest.approx(0.0)      # stays at the angle limit
    assert rate(0.0, -5.0) == pytest.approx(-0.2)
    assert _output(system, "fin_angle", [0.3]).tolist() == [0.3]  # no feedthrough: input left unset


_DEFAULT_SERVO = fin_actuator("servo", FinLimits())


@settings(max_examples=200, deadline=None)
@given(delta=st.floats(-0.4, 0.4), command=st.floats(-100.0, 100.0))
def test_fin_servo_keeps_the_fin_inside_its_limits(delta, command):
    system = _DEFAULT_SERVO
    rate = system.EvalTimeDerivatives(_context(system, [delta], fin_command=[command])).CopyToVector()[0]
    assert abs(rate) <= 0.2 + 1e-12
    if delta >= 0.4 - 1e-12:
        assert rate <= 1e-12
    if delta <= -0.4 + 1e-12:
        assert rate >= -1e-12


# ---------------------------------------------------------------- selectors
def test_vehicle_selector_views():
    system = vehicle_selector()
    state = np.arange(9.0)
    context = _context(system, state=state)
    out = {name: system.GetOutputPort(name).Eval(context).tolist()
           for name in ("vertical_plane_state", "horizontal_plane_state", "vertical_state", "horizontal_state")}
    names = dict(zip(VEHICLE_STATE, state))
    assert out["vertical_plane_state"] == [names["w"], names["q"], names["theta"]]
    assert out["horizontal_plane_state"] == [names["v"], names["r"]]
    assert out["vertical_state"] == [names[k] for k in ("w", "q", "theta", "x", "z")]
    assert out["horizontal_state"] == [names[k] for k in ("v", "r", "psi", "x", "y")]


def test_plane_state_selector():
    assert _output(plane_state_selector("vertical"), "plane_state", state=np.arange(5.0)).tolist() == [0.0, 1.0, 2.0]
    assert plane_state_selector("horizontal").GetOutputPort("plane_state").size() == 2


# ---------------------------------------------------------------- interface
@TemplateSystem.define("StandInController_")
def StandInController_(T):  # noqa: N802
    """A stand-in for ANFSMC: a LeafSystem with its own state (an integral) on the same ports."""

    class Impl(LeafSystem_[T]):
        def _construct(self, n, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._n = n
            self.DeclareVectorInputPort("plane_state", n)
            self.DeclareVectorInputPort("reference", n)
            self.DeclareContinuousState(BasicVector_[T]([0.0]))
            self.DeclareVectorOutputPort("fin_command", 1, self._command)
            self.state_names = ("integral",)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._n, converter=converter)

        def _error(self, context):
            n = self._n
            return self.get_input_port(0).Eval(context)[n - 1] - self.get_input_port(1).Eval(context)[n - 1]

        def _command(self, context, output):
            output.SetFromVector(np.array([-self._error(context) - 0.1 * context.get_continuous_state_vector()[0]]))

        def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802
            derivatives.get_mutable_vector().SetFromVector(np.array([self._error(context)]))

    return Impl


def _stateful_controller(plane: str):
    """A stand-in for ANFSMC: a system with its own state on the same ports."""
    system = StandInController_[None](3 if plane == "vertical" else 2)
    system.set_name("anything")
    return system


def test_stand_in_controller_evaluates():
    system = _stateful_controller("horizontal")
    context = _context(system, [0.5], plane_state=[0.1, 0.3], reference=[0.0, 0.1])
    assert system.GetOutputPort("fin_command").Eval(context)[0] == pytest.approx(-0.2 - 0.05)
    assert system.EvalTimeDerivatives(context).CopyToVector()[0] == pytest.approx(0.2)


def test_resolve_controller_accepts_systems_factories_and_mappings():
    gains = {"vertical": paper.VERTICAL["K"], "horizontal": paper.HORIZONTAL["K"]}
    assert resolve_controller(gain_controllers(gains), "vertical").get_name() == "vertical_controller"
    system = resolve_controller({"horizontal": _stateful_controller("horizontal")}, "horizontal")
    assert system.get_name() == "horizontal_controller" and system.num_continuous_states() == 1
    assert resolve_controller(_stateful_controller, "vertical").GetInputPort("plane_state").size() == 3


def test_resolve_controller_rejects_a_wrong_interface():
    with pytest.raises(ValueError, match="plane_state"):
        resolve_controller(_stateful_controller("vertical"), "horizontal")
    wrong = StateSelector("state", 2, {"fin_command": [0]})  # input "state" (2), output fin_command (1)
    wrong.set_name("bad")
    with pytest.raises(ValueError, match="interface"):
        resolve_controller(wrong, "horizontal")
    with pytest.raises(KeyError, match="vertical"):
        resolve_controller({"horizontal": wrong}, "vertical")
