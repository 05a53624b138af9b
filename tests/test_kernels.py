"""The numba kernels of a compiled loop give the numpy path's numbers bit for bit (aurv_drake.fast.kernels)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.symbolic import Variable, abs as sym_abs, atan, atan2, ceil, cos, exp, floor, if_then_else, log, \
    max as sym_max, min as sym_min, pow as sym_pow, sin, sqrt, tanh, logical_and, logical_not, logical_or

from aurv_drake.fast.compiled import numpy_function
from aurv_drake.fast.kernels import NUMPY_EVALUATED, Kernel, kernel_plan

# One worker runs the module, so the Fig. 9 ANFSMC kernel (about 6 s to compile on a machine that has not
# cached it) is compiled once for the two tests that use it.
pytestmark = pytest.mark.xdist_group("kernels")


def _same(a: np.ndarray, b: np.ndarray, what) -> None:
    """Bit for bit, except that a NaN is any NaN: IEEE leaves the sign of a NaN result open, and the
    C compiler may order the operands of ``*`` and ``+`` differently from numpy (no number changes)."""
    assert np.array_equal(np.isnan(a), np.isnan(b)), what
    assert np.where(np.isnan(a), 0.0, a).tobytes() == np.where(np.isnan(b), 0.0, b).tobytes(), what


def _awkward_columns(n: int, batch: int, seed: int = 0) -> np.ndarray:
    """Random values plus the ones where a scalar rule could part from numpy's: NaN, ±0, ±inf, ties."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3.0, 3.0, (n, batch))
    specials = [np.nan, 0.0, -0.0, np.inf, -np.inf, 1.0]
    for column, value in enumerate(specials):
        x[:, column] = value
    x[0, len(specials):len(specials) + 6] = np.array(specials)       # one special against ordinary values
    x[1, len(specials) + 6:len(specials) + 12] = np.array(specials)
    x[:, -1] = x[0, -1]                                                # an exact tie
    return x


def test_every_kind_the_emitter_knows_gives_numpys_bits():
    """Every expression and formula kind of the emitter, on NaN, signed zeros, infinities and ties."""
    t, a, b = Variable("t"), Variable("a"), Variable("b")
    positive = sym_abs(b) + 0.1
    expressions = [
        a + b * t, a * b - 2.5, a / b, sym_min(a, b), sym_max(a, b), sym_min(b, a), sym_max(b, a),
        if_then_else(a > b, a, b), if_then_else(a <= b, 1.0, -1.0), if_then_else(a == b, a, 0.0),
        if_then_else(logical_and(a > 0, b < 0), a, b), if_then_else(logical_or(a > 1, b > 1), 2.0, 3.0),
        if_then_else(logical_not(a >= b), a - b, b - a), sym_abs(a), sqrt(positive), floor(a), ceil(b),
        cos(a), sin(b), tanh(a), atan(b), atan2(a, b), exp(a), log(positive), sym_pow(positive, a), a * a,
        cos(cos(a) + sin(b)),          # a call of a call: three stages where numpy evaluates cos
    ]
    arguments = {"t": [t], "x": [a, b]}
    x = _awkward_columns(2, 97)
    reference = numpy_function(expressions, arguments, into=True)
    with np.errstate(all="ignore"):
        expected = reference(t=0.75, x=x, out=np.empty((len(expressions), x.shape[1])))
        plan = kernel_plan(expressions, arguments)
        got = Kernel(plan)(0.75, x, np.zeros((0, 1)), np.empty((len(expressions), x.shape[1])))
    # tanh, arctan, cos, ... are numpy's (NUMPY_EVALUATED), between the numba stages: cos(cos(a) + sin(b)) is a
    # call of a call, so three stages; every other expression needs at most one numpy step.
    assert "np.cos" in NUMPY_EVALUATED and plan.stages == 3 and plan.outputs == len(expressions)
    assert "np.cos(" not in plan.source and "np.tanh(" not in plan.source and "np.exp(" not in plan.source
    for row in range(len(expressions)):
        _same(got[row], expected[row], (row, str(expressions[row])))


def test_a_parameter_of_one_column_is_every_draws():
    t, a, k = Variable("t"), Variable("a"), Variable("k")
    expressions = [k * a + t, cos(k) * a]
    arguments = {"t": [t], "x": [a], "p": [k]}
    x = np.linspace(-1.0, 1.0, 9)[None, :]
    kernel = Kernel(kernel_plan(expressions, arguments))
    shared = kernel(2.0, x, np.array([[0.5]]), np.empty((2, 9)))
    wide = kernel(2.0, x, np.full((1, 9), 0.5), np.empty((2, 9)))
    assert shared.tobytes() == wide.tobytes()
    np.testing.assert_array_equal(shared[0], 0.5 * x[0] + 2.0)


def _mission_job(controller: str, count: int, duration: float = 600.0):
    from aurv_drake.design.gains import proposed_gains
    from aurv_drake.fast.monte_carlo import BatchJob, MetricSpec, factors_from_unit, unit_draws
    from aurv_drake.loops.scenarios import CircleScenario

    scenario = CircleScenario(duration_s=duration, transient_s=duration / 2)
    gains = None if controller == "anfsmc" else proposed_gains()
    return BatchJob(scenario, controller, factors_from_unit(unit_draws(count, 3), 20.0),
                    MetricSpec(duration, duration / 2), gains=gains)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["gains", "anfsmc"])
def test_the_fig9_loops_kernel_is_the_numpy_path_bit_for_bit(controller):
    """The Fig. 9 loop (robust state feedback; ANFSMC, about 1,100 operations) at perturbed states,
    one draw NaN and one far off: ẋ, every metric output and the closed-loop eigenvalues, bit for bit."""
    from aurv_drake.fast.integration import closed_loop_eigenvalues
    from aurv_drake.fast.kernels import JitLoop, jit_loop
    from aurv_drake.fast.monte_carlo import MissionMetrics, parameter_table, compiled_job_loop

    job = _mission_job(controller, 40)
    loop, series = compiled_job_loop(job)
    table = parameter_table(job, loop)
    ports = MissionMetrics(series, job.spec, 1, job.sample_period_s).ports
    rng = np.random.default_rng(1)
    x = loop.initial_state[:, None] + 0.3 * rng.standard_normal((loop.num_states, 40))
    x[:, 0] = np.nan
    x[:, 1] *= 50.0
    jit = jit_loop(loop, ports)
    assert isinstance(jit, JitLoop) and jit_loop(loop, ports) is jit       # compiled once per loop and ports
    with np.errstate(all="ignore"):
        for t in (0.0, 37.25):
            expected, outputs = loop.evaluate(t, x, table, ports)
            got, got_outputs = jit.evaluate(t, x, table)
            _same(got, expected, "xdot")
            _same(jit.rhs(t, x, table), loop.rhs(t, x, table), "rhs")
            for port in ports:
                _same(got_outputs[port], outputs[port], port)
            assert np.isnan(got[:, 0]).any() and np.isfinite(got[:, 2:]).all()
    x = x[:, :8]
    kernel = closed_loop_eigenvalues(loop, x, parameters=table[:, :8], ports=ports, compiled=True)
    numpy = closed_loop_eigenvalues(loop, x, parameters=table[:, :8], ports=ports, compiled=False)
    assert kernel.tobytes() == numpy.tobytes()
    assert np.all(kernel[0] == 0.0) and np.isfinite(kernel).all() and (kernel[2:].real < 0).any()


def _batch_metrics(job, compiled: bool) -> dict:
    """What :func:`aurv_drake.fast.monte_carlo.run_batch_job` computes for ``job`` (one block), with the
    path chosen here: ``integrate_fixed_step(..., compiled=compiled)``."""
    from aurv_drake.fast.integration import integrate_fixed_step
    from aurv_drake.fast.monte_carlo import (MissionMetrics, compiled_job_loop, job_step, parameter_table,
                                             safety_bounds_function)

    loop, series = compiled_job_loop(job)
    method, step = job_step(job)
    period = job.sample_period_s
    metrics = MissionMetrics(series, job.spec, job.batch, period)
    result = integrate_fixed_step(loop, job.spec.duration_s, job.batch, step=step, method=method,
                                  parameters=parameter_table(job, loop), observers=(metrics,),
                                  observe_every=max(1, int(round(period / step))),
                                  bounds=safety_bounds_function(loop, job.scenario.bounds), compiled=compiled)
    return dict(metrics.result(), failed=result.failed, failure_time=result.failure_time,
                final_state=result.final_state)


@pytest.mark.slow
def test_a_batch_gives_the_same_bits_on_either_path():
    """ANFSMC on the circle, 60 s, 6 draws at ±20 %: every metric, kernel (compiled=True) or numpy
    (compiled=False), bit for bit; and run_batch_job (the kernel path) gives the same metrics."""
    from aurv_drake.fast.monte_carlo import run_batch_job

    job = _mission_job("anfsmc", 6, duration=60.0)
    numpy, kernel = (_batch_metrics(job, compiled) for compiled in (False, True))
    assert numpy.keys() == kernel.keys()
    for name in numpy:
        _same(kernel[name], numpy[name], name)
    assert np.isfinite(numpy["cross_track_rms_after_transient_m"]).any()
    batch = run_batch_job(job)
    for name in set(batch) & set(numpy):
        _same(batch[name], numpy[name], ("run_batch_job", name))
    assert {"cross_track_rms_after_transient_m", "failed", "failure_time"} <= set(batch)


@pytest.mark.slow
def test_failing_draws_are_flagged_alike_on_either_path():
    """The Fig. 9 state feedback from a NaN state, a state outside the safety bounds and ordinary ones:
    failed, failure time and final state bit for bit, kernel path or numpy."""
    from aurv_drake.fast.integration import integrate_fixed_step
    from aurv_drake.fast.monte_carlo import parameter_table, compiled_job_loop, safety_bounds_function

    job = _mission_job("gains", 40, duration=20.0)
    loop, _ = compiled_job_loop(job)
    table = parameter_table(job, loop)
    x0 = np.array(np.broadcast_to(loop.initial_state[:, None], (loop.num_states, 40)))
    x0[:, 0] = np.nan
    x0[:, 1] *= 1e3
    x0[loop.state_names.index("vehicle.theta"), 2] = 1.5
    numpy, kernel = (integrate_fixed_step(loop, 20.0, 40, step=0.25, method="rk3", initial_state=x0,
                                          parameters=table, bounds=safety_bounds_function(loop, job.scenario.bounds),
                                          compiled=compiled) for compiled in (False, True))
    assert numpy.failed[:3].all() and not numpy.failed[3:].any()
    assert numpy.failed.tobytes() == kernel.failed.tobytes()
    assert numpy.failure_time.tobytes() == kernel.failure_time.tobytes()
    _same(kernel.final_state, numpy.final_state, "final state")
