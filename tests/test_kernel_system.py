"""The single-mission kernel system computes what Drake's SymbolicVectorSystem computes, bit for bit
(aurv_drake.fast.kernel_system)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pydrake.symbolic import Variable, pow as sym_pow, sqrt, tanh
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, SymbolicVectorSystem

from aurv_drake.model.anfsmc import AnfsmcGains, anfsmc_controller_factory
from aurv_drake.fast.compiled import _Emitter, compile_loop
from aurv_drake.loops.diagrams import ScenarioLoop, gain_controllers, scenario_loop
from aurv_drake.model.disturbances import CurrentSettings, NoiseSettings
from aurv_drake.design.gains import proposed_gains
from aurv_drake.fast.kernel_system import KernelSystem, fast_system, kernel_source
from aurv_drake.loops.scenarios import CircleScenario, DepthStepsScenario, SplineScenario
from aurv_drake.simulation import simulate


def _derivatives(system, state, t, parameter=None):
    context = system.CreateDefaultContext()
    context.SetTime(t)
    context.SetContinuousState(state)
    if parameter is not None:
        context.get_mutable_numeric_parameter(0).SetFromVector(parameter)
    return system.EvalTimeDerivatives(context).CopyToVector()


def test_a_linear_loop_by_hand():
    """ẋ = A x of a LinearSystem: the kernel's derivatives, its state output and its Context."""
    a = np.array([[-6.0, 1.0], [0.5, -0.25]])
    builder = DiagramBuilder()
    linear = builder.AddNamedSystem("linear", LinearSystem(a, np.zeros((2, 0)), np.eye(2), np.zeros((2, 0))))
    linear.configure_default_state([1.0, -2.0])
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {"linear": linear}, {}), ports=())
    source = kernel_source(compiled)
    system = KernelSystem(compiled, source)
    context = system.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(), [1.0, -2.0])
    np.testing.assert_array_equal(context.get_numeric_parameter(0).CopyToVector(), source.constants)
    context.SetContinuousState([3.0, 4.0])
    np.testing.assert_array_equal(system.EvalTimeDerivatives(context).CopyToVector(),
                                  [-6.0 * 3.0 + 1.0 * 4.0, 0.5 * 3.0 - 0.25 * 4.0])
    np.testing.assert_array_equal(system.GetOutputPort("state").Eval(context), [3.0, 4.0])
    assert system.state_names == ("linear.x0", "linear.x1")
    # Another A of the same pattern: the same kernel, its constants read from the Context.
    b = np.array([[-7.0, 1.0], [0.75, -0.5]])
    builder = DiagramBuilder()
    other = builder.AddNamedSystem("linear", LinearSystem(b, np.zeros((2, 0)), np.eye(2), np.zeros((2, 0))))
    other_source = kernel_source(compile_loop(ScenarioLoop(None, builder.Build(), {"linear": other}, {}), ports=()))
    assert other_source.name == source.name
    context.get_mutable_numeric_parameter(0).SetFromVector(other_source.constants)
    np.testing.assert_array_equal(system.EvalTimeDerivatives(context).CopyToVector(),
                                  [-7.0 * 3.0 + 1.0 * 4.0, 0.75 * 3.0 - 0.5 * 4.0])


def test_the_kernel_rounds_as_drakes_evaluator():
    """Where the order of the operations changes the rounding, the kernel takes Drake's: the C library's
    pow(v, 2) (not always v * v), and a sum's term ``0.01 * x * y`` as (x * y) * 0.01 (not (0.01 * x) * y)."""
    x, y = Variable("x"), Variable("y")
    dynamics = [sym_pow(x + y, 2) + sym_pow(x, 3) * tanh(y), sqrt(sym_pow(x, 2) + 1.0) + 0.01 * x * y * tanh(x)]
    system = SymbolicVectorSystem(state=[x, y], dynamics=dynamics, output=[x, y])
    builder = DiagramBuilder()
    builder.AddNamedSystem("symbolic", system)
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {}, {}), ports=())
    kernel = KernelSystem(compiled)
    rng = np.random.default_rng(3)
    states = rng.standard_normal((400, 2)) * 3.0
    # The cases the kernel must get right are among the samples:
    assert sum(math.pow(a + b, 2) != (a + b) * (a + b) for a, b in states) > 0
    assert sum((0.01 * a) * b * math.tanh(a) != (a * b * math.tanh(a)) * 0.01 for a, b in states) > 0
    for state in states:
        np.testing.assert_array_equal(_derivatives(kernel, state, 0.0), _derivatives(system, state, 0.0))
    emitter = _Emitter({x.get_id(): "x", y.get_id(): "y"}, scalar=True, drake=True)
    emitter.emit(sym_pow(x, 2) * 3.0 + 0.01 * x * y)
    assert emitter.lines == ["    e0 = x * y", "    e1 = e0 * c_1", "    e2 = math.pow(x, c_3)", "    e3 = c_2 * e2",
                             "    e4 = c_0 + e1 + e3"], emitter.lines
    assert emitter.constants == [0.0, 0.01, 3.0, 2.0]


_LOOPS = {
    "fig9 robust state feedback": lambda: scenario_loop(CircleScenario(duration_s=60.0), gain_controllers(proposed_gains())),
    "fig9 ANFSMC": lambda: scenario_loop(CircleScenario(duration_s=60.0), anfsmc_controller_factory()),
    "fig8 ANFSMC": lambda: scenario_loop(SplineScenario(duration_s=60.0), anfsmc_controller_factory()),
    "fig5 robust state feedback": lambda: scenario_loop(DepthStepsScenario(duration_s=60.0),
                                                        gain_controllers(proposed_gains())),
    "fig9 current and noise": lambda: scenario_loop(
        CircleScenario(duration_s=60.0), gain_controllers(proposed_gains()),
        current=CurrentSettings(constant=(0.1, -0.05, 0.0), amplitude=(0.05, 0.05, 0.0)),
        noise=NoiseSettings(std=(0.01, 0.01), indices=(5, 8), seed=2)),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(_LOOPS))
def test_kernel_derivatives_are_the_symbolic_systems_bit_for_bit(name):
    """At perturbed states and times: every entry of ẋ equal to the SymbolicVectorSystem's."""
    compiled = compile_loop(_LOOPS[name]())
    kernel, symbolic = KernelSystem(compiled), compiled.symbolic_system()
    rng = np.random.default_rng(0)
    scale = np.maximum(1.0, np.abs(compiled.initial_state))
    for k in range(60):
        state = compiled.initial_state + 0.05 * scale * rng.standard_normal(compiled.num_states)
        t = float(rng.uniform(0.0, 60.0))
        np.testing.assert_array_equal(_derivatives(kernel, state, t), _derivatives(symbolic, state, t), err_msg=name)


def _corrected_fig9_with_a_fast_servo():
    from aurv_drake.model.corrected import corrected_controllers, corrected_scenario
    from aurv_drake.model.controllers import FinLimits

    scenario = corrected_scenario(CircleScenario(duration_s=60.0))
    scenario = dataclasses.replace(scenario, fins=FinLimits(max_angle_rad=0.4, max_rate_rad_s=None, time_constant_s=0.1),
                                   integrator=dataclasses.replace(scenario.integrator, max_step_s=0.1))
    return scenario, corrected_controllers(proposed_gains())


_MISSIONS = {
    # powers of the path polynomial, IfThenElse, tanh
    "fig8 ANFSMC": lambda: (SplineScenario(duration_s=120.0), anfsmc_controller_factory()),
    # sums with products of several factors times a coefficient: Drake's order of rounding
    "fig9 corrected law, servo 0.1 s": _corrected_fig9_with_a_fast_servo,
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(_MISSIONS))
def test_a_mission_is_the_same_on_either_system(name, monkeypatch):
    """Every sample of every series and the step count, on the SymbolicVectorSystem and on the kernel
    (both on Drake's Simulator), and as a mission kernel (aurv_drake.fast.mission_kernels)."""
    from aurv_drake.simulation import _run_on_simulator, chunk_ends

    scenario, controller = _MISSIONS[name]()
    runs = {}
    for flag in ("0", "1"):         # 0: the SymbolicVectorSystem; 1: the mission kernel
        monkeypatch.setenv("AURV_DRAKE_JIT", flag)
        runs[flag] = simulate(scenario, controller)
    assert runs["0"].steps == runs["1"].steps
    np.testing.assert_array_equal(runs["0"].state, runs["1"].state)
    for series in runs["0"].series:
        np.testing.assert_array_equal(runs["0"][series], runs["1"][series], err_msg=series)
    compiled = compile_loop(scenario_loop(scenario, controller))
    assert isinstance(fast_system(compiled), KernelSystem)          # forced by AURV_DRAKE_JIT=1
    times, states, outcome = _run_on_simulator(compiled, scenario, chunk_ends(scenario.duration_s),
                                               lambda x, t, steps: False)
    assert outcome.steps == runs["0"].steps and outcome.stopped_at is None and outcome.error is None
    np.testing.assert_array_equal(times, runs["0"].time)
    np.testing.assert_array_equal(states, runs["0"].state)


def test_loops_that_differ_in_their_values_share_a_kernel():
    """A loop that differs only in its gains: the same kernel; its constants give its ẋ, bit for bit."""
    scenario = SplineScenario(duration_s=120.0)
    gains = AnfsmcGains()
    gains = dataclasses.replace(gains, yaw=dataclasses.replace(gains.yaw, surface_slope=1.5 * gains.yaw.surface_slope))
    other = compile_loop(scenario_loop(scenario, anfsmc_controller_factory(gains)))
    base = compile_loop(scenario_loop(scenario, anfsmc_controller_factory()))
    a, b = kernel_source(base), kernel_source(other)
    assert a.name == b.name and not np.array_equal(a.constants, b.constants)
    # The other loop's constants in the first loop's kernel: the other loop's ẋ, bit for bit.
    kernel = KernelSystem(base, a)
    state = base.initial_state + 0.01
    np.testing.assert_array_equal(_derivatives(kernel, state, 3.0, b.constants),
                                  _derivatives(other.symbolic_system(), state, 3.0))


def test_which_system_a_mission_gets(monkeypatch, tmp_path):
    """The kernel where the SymbolicVectorSystem costs at least COMPILE_US per evaluation (compiled
    once, then loaded), else the SymbolicVectorSystem, even with the kernel cached; AURV_DRAKE_JIT
    forces either.  The costs are set here (the policy is tested, not this machine's speed); an
    empty kernel cache of its own."""
    import aurv_drake.fast.kernel_system as kernel_system
    from aurv_drake.fast.kernels import compiled_functions, is_cached

    monkeypatch.setenv("AURV_DRAKE_CACHE", str(tmp_path))
    compiled_functions.cache_clear()
    small = compile_loop(scenario_loop(DepthStepsScenario(duration_s=10.0), gain_controllers(proposed_gains())))
    large = compile_loop(scenario_loop(CircleScenario(duration_s=10.0), anfsmc_controller_factory()))
    measured = kernel_system.symbolic_cost_us(large.symbolic_system(), large.initial_state)
    assert 0.0 < measured < math.inf
    costs = {small.num_states: 0.5 * kernel_system.COMPILE_US, large.num_states: 2.0 * kernel_system.COMPILE_US}
    monkeypatch.setattr(kernel_system, "symbolic_cost_us", lambda system, state: costs[len(state)])

    def kind(loop):
        return "kernel" if isinstance(fast_system(loop), KernelSystem) else "symbolic"

    assert (kind(small), kind(large)) == ("symbolic", "kernel")
    assert is_cached(kernel_source(large).name) and not is_cached(kernel_source(small).name)
    monkeypatch.setenv("AURV_DRAKE_JIT", "1")
    assert kind(small) == "kernel"                    # forced; now cached
    assert is_cached(kernel_source(small).name)
    monkeypatch.setenv("AURV_DRAKE_JIT", "0")
    assert kind(large) == "symbolic"
    monkeypatch.delenv("AURV_DRAKE_JIT")
    assert (kind(small), kind(large)) == ("symbolic", "kernel")     # small: cached, but not worth it
    monkeypatch.setenv("AURV_DRAKE_JIT", "sometimes")
    with pytest.raises(ValueError, match="AURV_DRAKE_JIT must be 0, 1 or unset"):
        fast_system(small)


def test_a_loop_that_fails_at_its_initial_state_is_left_to_the_simulator(monkeypatch):
    """Drake's evaluator refuses 1 / 0 at the initial state: the fast path's choice does not raise, the
    run does (Drake's error; simulate() raises it as a SimulationDiverged), on the mission kernel's path
    too (its ẋ is inf there, so it leaves the run to Drake's Simulator)."""
    from aurv_drake.simulation import run_compiled, chunk_ends

    x = Variable("x")
    builder = DiagramBuilder()
    builder.AddNamedSystem("symbolic", SymbolicVectorSystem(state=[x], dynamics=[1.0 / x], output=[x]))
    compiled = compile_loop(ScenarioLoop(None, builder.Build(), {}, {}), ports=())
    system = fast_system(compiled)
    assert type(system).__name__.startswith("SymbolicVectorSystem")
    scenario = DepthStepsScenario(duration_s=10.0)
    for flag in ("0", "1"):
        monkeypatch.setenv("AURV_DRAKE_JIT", flag)
        if flag == "1":
            monkeypatch.setattr("aurv_drake.fast.kernel_system.jit_forced", lambda: False)   # Drake's evaluator
        times, states, outcome = run_compiled(compiled, scenario, chunk_ends(10.0), lambda x, t, steps: False)
        assert "Division by zero" in str(outcome.error) and outcome.error_time == 0.0 and outcome.steps == 0
