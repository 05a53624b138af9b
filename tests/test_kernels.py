"""The numba kernels of a compiled loop give the numpy path's numbers bit for bit (aurv_drake.fast.kernels)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.symbolic import Variable, abs as sym_abs, atan, atan2, ceil, cos, exp, floor, if_then_else, log, \
    max as sym_max, min as sym_min, pow as sym_pow, sin, sqrt, tanh, logical_and, logical_not, logical_or

from aurv_drake.fast.compiled import numpy_function
from aurv_drake.fast.kernels import Kernel, kernel_evaluated, kernel_plan, saturation_values, worth_compiling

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
    # tanh, arctan, ... are one numpy step; cos(cos(a) + sin(b)) two more unless the kernel computes cos itself.
    assert plan.stages == (2 if "np.cos" in kernel_evaluated() else 3) and plan.outputs == len(expressions)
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


def test_saturation_values_follow_clamps_through_arithmetic_with_literals():
    lines = [("e1", "_max(x_0, -1.0)"), ("e2", "_min(e1, 1.0)"), ("e3", "3.0 * e2"), ("e4", "e3 + x_1"),
             ("e5", "_where(e9, 0.0, 2.0)"), ("e6", "-1.0 * e5 / 4.0"), ("e7", "np.sqrt(e2)"), ("e8", "e2 * e3")]
    assert saturation_values(lines) == {"e1": (-1.0,), "e2": (-1.0, 1.0), "e3": (-3.0, 3.0), "e5": (2.0,),
                                        "e6": (-0.5,), "e8": (-3.0, 3.0)}   # e8: every pair of {-1, 1}, {-3, 3}


def test_the_kernels_own_functions_are_numpys_and_a_saturated_call_is_a_lookup_of_numpys_value():
    """kernel_evaluated() holds only functions whose kernel values are numpy's; a clamped argument's
    bounds are looked up (numpy's values), at the bounds, inside, beyond, and on NaN, ±0, ±inf."""
    from aurv_drake.fast.kernels import NUMPY_EVALUATED

    t, a = Variable("t"), Variable("a")
    assert kernel_evaluated() <= NUMPY_EVALUATED
    clamp = sym_min(sym_max(a, -1.0), 1.0)
    expressions = [cos(np.pi * clamp), sin(0.5 * sym_max(a, 0.25)), cos(a), sin(a), tanh(np.pi * clamp),
                   cos(0.5 + clamp)]      # bounds of different cosines: -0.5 and 1.5
    arguments = {"t": [t], "x": [a]}
    rng = np.random.default_rng(7)
    values = np.concatenate([[-1.0, 1.0, -0.999, 0.999, 0.25, 0.0, -0.0, np.nan, np.inf, -np.inf],
                             rng.uniform(-3.0, 3.0, 4000), 10.0 ** rng.uniform(-8, 8, 2000)])
    x = values[None, :]
    with np.errstate(all="ignore"):
        expected = numpy_function(expressions, arguments, into=True)(t=0.0, x=x, out=np.empty((6, x.shape[1])))
        plans = {"default": kernel_plan(expressions, arguments), "numpy": kernel_plan(expressions, arguments,
                                                                                        in_kernel=frozenset())}
        for label, plan in plans.items():
            got = Kernel(plan)(0.0, x, np.zeros((0, 1)), np.empty((6, x.shape[1])))
            for row in range(len(expressions)):
                _same(got[row], expected[row], (label, row))
    assert "_at_" not in plans["numpy"].source and plans["numpy"].stages == 2
    if "np.cos" in kernel_evaluated():
        assert "_at_cos_2(e" in plans["default"].source and "-3.141592653589793, -1.0" in plans["default"].source
    assert np.count_nonzero(np.abs(np.pi * np.clip(values, -1, 1)) == np.pi) > 1000     # the lookups are taken


def test_kernel_evaluated_can_be_switched_off(monkeypatch):
    from aurv_drake.fast import kernels

    kernels.kernel_evaluated.cache_clear()
    monkeypatch.setenv("AURV_DRAKE_JIT_LIBM", "0")
    try:
        assert kernels.kernel_evaluated() == frozenset()
    finally:
        kernels.kernel_evaluated.cache_clear()


def test_worth_compiling_follows_the_estimate_and_the_override(monkeypatch):
    monkeypatch.delenv("AURV_DRAKE_JIT", raising=False)
    # 1,100 operations x 7,200 evaluations x 500 draws: numpy ~ 9 s, compiling ~ 6.5 s.
    assert worth_compiling(1100, 7200, 500)
    assert worth_compiling(300, 100, 10, cached=True)
    # 300 operations x 100 evaluations x 10 draws: numpy ~ 12 ms.
    assert not worth_compiling(300, 100, 10)
    # x 4,000 evaluations: numpy ~ 0.5 s, against 0.25 s for the vector stages and 2.5 s for numba's.
    assert worth_compiling(300, 4000, 10)
    monkeypatch.setenv("AURV_DRAKE_VECTOR", "0")
    assert not worth_compiling(300, 4000, 10) and worth_compiling(1100, 7200, 500)
    monkeypatch.delenv("AURV_DRAKE_VECTOR")
    monkeypatch.setenv("AURV_DRAKE_JIT", "1")
    assert worth_compiling(300, 100, 10)
    monkeypatch.setenv("AURV_DRAKE_JIT", "0")
    assert not worth_compiling(1100, 7200, 500)
    monkeypatch.setenv("AURV_DRAKE_JIT", "yes")
    with pytest.raises(ValueError, match="AURV_DRAKE_JIT must be 0, 1 or unset"):
        worth_compiling(1, 1, 1)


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
def test_the_fig9_loops_kernel_is_the_numpy_path_bit_for_bit(controller, monkeypatch):
    """The Fig. 9 loop (robust state feedback; ANFSMC, about 1,100 operations) at perturbed states,
    one draw NaN and one far off: ẋ and every metric output, bit for bit."""
    from aurv_drake.fast.kernels import jit_loop
    from aurv_drake.fast.monte_carlo import MissionMetrics, _parameter_table, compiled_job_loop

    monkeypatch.setenv("AURV_DRAKE_JIT", "1")
    job = _mission_job(controller, 40)
    loop, series = compiled_job_loop(job)
    table = _parameter_table(job, loop)
    ports = MissionMetrics(series, job.spec, 1, job.sample_period_s).ports
    rng = np.random.default_rng(1)
    x = loop.initial_state[:, None] + 0.3 * rng.standard_normal((loop.num_states, 40))
    x[:, 0] = np.nan
    x[:, 1] *= 50.0
    jit = jit_loop(loop, ports, evaluations=1, batch=40)
    assert jit._kernel.vector          # the SIMD stages (aurv_drake.fast.vector_kernels) translate the whole loop
    with np.errstate(all="ignore"):
        for t in (0.0, 37.25):
            expected, outputs = loop.evaluate(t, x, table, ports)
            got, got_outputs = jit.evaluate(t, x, table)
            _same(got, expected, "xdot")
            _same(jit.rhs(t, x, table), loop.rhs(t, x, table), "rhs")
            for port in ports:
                _same(got_outputs[port], outputs[port], port)
            assert np.isnan(got[:, 0]).any() and np.isfinite(got[:, 2:]).all()


@pytest.mark.slow
def test_a_batch_gives_the_same_bits_on_either_path(monkeypatch):
    """ANFSMC on the circle, 60 s, 6 draws at ±20 %: every metric of run_batch_job, kernel or numpy."""
    from aurv_drake.fast.monte_carlo import run_batch_job

    job = _mission_job("anfsmc", 6, duration=60.0)
    runs = []
    for flag in ("0", "1"):
        monkeypatch.setenv("AURV_DRAKE_JIT", flag)
        runs.append(run_batch_job(job))
    assert runs[0].keys() == runs[1].keys()
    for name in runs[0]:
        assert runs[0][name].tobytes() == runs[1][name].tobytes(), name
    assert np.isfinite(runs[0]["cross_track_rms_after_transient_m"]).any()


@pytest.mark.slow
@pytest.mark.parametrize("method", ["rk3", "rk4"])
def test_the_fused_runge_kutta_combinations_give_the_numpy_paths_bits(method, monkeypatch):
    """State feedback on the circle, 30 s, 5 draws at ±20 %, either method: the kernel path (with the
    fused combinations of aurv_drake.fast.integration) and the numpy path, every metric bit for bit."""
    from dataclasses import replace

    from aurv_drake.fast.monte_carlo import run_batch_job

    job = replace(_mission_job("gains", 5, duration=30.0), method=method, step_s=0.25)
    runs = []
    for flag in ("0", "1"):
        monkeypatch.setenv("AURV_DRAKE_JIT", flag)
        runs.append(run_batch_job(job))
    for name in runs[0]:
        assert runs[0][name].tobytes() == runs[1][name].tobytes(), (method, name)
    assert (runs[0]["stages"] == {"rk3": 3.0, "rk4": 4.0}[method]).all()


def test_the_compiled_health_check_is_the_numpy_one():
    """HealthCheck.valid of a batch (one compiled pass) against its numpy code: NaN and inf anywhere,
    every bound exactly met and just broken, absent quantities."""
    from aurv_drake.loops import health
    from aurv_drake.loops.scenarios import SafetyBounds

    bounds = SafetyBounds()
    rng = np.random.default_rng(2)
    for names in (["v.w", "vehicle.q", "vehicle.theta", "vehicle.z", "vehicle.r", "c.x"], ["vertical_plant.z", "c.y"]):
        check = health.HealthCheck(names, bounds)
        x = rng.normal(size=(len(names), 300))
        rows = check.indices
        if "z" in rows:
            x[rows["z"]] = rng.uniform(bounds.min_depth_m - 5.0, bounds.max_depth_m + 5.0, 300)
            x[rows["z"], 2:4] = bounds.min_depth_m, bounds.max_depth_m
            x[rows["z"], 4:6] = np.nextafter(bounds.min_depth_m, -np.inf), np.nextafter(bounds.max_depth_m, np.inf)
        if "theta" in rows:
            x[rows["theta"], 6:8] = bounds.max_abs_pitch_rad, -np.nextafter(bounds.max_abs_pitch_rad, np.inf)
            x[rows["r"], 8] = np.nan
        x[0, 0], x[-1, 1] = np.nan, -np.inf
        compiled = check.valid(x)
        numpy = health.HealthCheck(names, bounds).valid(np.asfortranarray(x))      # not C-contiguous: numpy
        assert compiled.dtype == bool and np.array_equal(compiled, numpy), names
        assert not compiled[:2].any() and compiled.any() and not compiled.all()


@pytest.mark.slow
def test_failing_draws_are_flagged_alike_on_either_path(monkeypatch):
    """The Fig. 9 state feedback from a NaN state, a state outside the safety bounds and ordinary ones:
    failed, failure time and final state bit for bit, kernel path or numpy."""
    from aurv_drake.fast.integration import integrate_fixed_step
    from aurv_drake.fast.monte_carlo import _parameter_table, compiled_job_loop, safety_bounds_function

    job = _mission_job("gains", 40, duration=20.0)
    loop, _ = compiled_job_loop(job)
    table = _parameter_table(job, loop)
    x0 = np.array(np.broadcast_to(loop.initial_state[:, None], (loop.num_states, 40)))
    x0[:, 0] = np.nan
    x0[:, 1] *= 1e3
    x0[loop.state_names.index("vehicle.theta"), 2] = 1.5
    runs = []
    for flag in ("0", "1"):
        monkeypatch.setenv("AURV_DRAKE_JIT", flag)
        runs.append(integrate_fixed_step(loop, 20.0, 40, step=0.25, method="rk3", initial_state=x0,
                                         parameters=table, bounds=safety_bounds_function(loop, job.scenario.bounds)))
    numpy, kernel = runs
    assert numpy.failed[:3].all() and not numpy.failed[3:].any()
    assert numpy.failed.tobytes() == kernel.failed.tobytes()
    assert numpy.failure_time.tobytes() == kernel.failure_time.tobytes()
    _same(kernel.final_state, numpy.final_state, "final state")


@pytest.mark.slow
def test_kernel_cache_is_written_once_and_an_unwritable_cache_compiles_in_memory(tmp_path, monkeypatch):
    """A kernel compiled into a fresh cache leaves its source and a ready marker; a cache that cannot be
    written is no cache (compiled in memory, same numbers)."""
    from aurv_drake.fast import kernels

    t, a = Variable("t"), Variable("a")
    expressions = [cos(a) * t + _unique_constant(tmp_path), sym_max(a, 0.25 * t)]
    arguments = {"t": [t], "x": [a]}
    x = np.linspace(-2.0, 2.0, 11)[None, :]
    expected = numpy_function(expressions, arguments, into=True)(t=1.5, x=x, out=np.empty((2, 11)))

    monkeypatch.setenv("AURV_DRAKE_CACHE", str(tmp_path / "cache"))
    plan = kernel_plan(expressions, arguments)
    directory = kernels.cache_directory()
    assert directory.parent == tmp_path / "cache"
    for vector in (False, True):
        name = kernels.kernel_name(plan.source + str(vector))
        assert not kernels.is_cached(name)
        kernel = Kernel(plan, name, vector=vector)
        assert kernel.vector == vector
        _same(kernel(1.5, x, np.zeros((0, 1)), np.empty((2, 11))), expected, ("cached kernel", vector))
        assert kernels.is_cached(name)
        if vector:      # the machine code, per CPU
            assert len(list(directory.glob(f"{name}.vector-*.o"))) == 1
        else:           # the source, beside numba's cache
            assert (directory / f"{name}.py").read_text() == plan.source

    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    monkeypatch.setenv("AURV_DRAKE_CACHE", str(blocked))
    assert kernels.cache_directory() is None and not kernels.is_cached(name)
    other = Kernel(kernel_plan(expressions[::-1], arguments))(1.5, x, np.zeros((0, 1)), np.empty((2, 11)))
    _same(other[::-1], expected, "in-memory kernel")


def _unique_constant(path) -> float:
    """A constant that makes the test's expressions (so its kernel) new in every run."""
    return float(abs(hash(str(path))) % 10_000) / 10_000.0
