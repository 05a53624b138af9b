"""Bounds before work, no hangs (issue 27, items 4 and 5).

Each input a hostile but fair tester found is refused before any work with a
one-line :class:`~aurv_drake.loops.scenarios.ScenarioError` (or ``ValueError`` for the
plant parameters) naming the field, its value (shortened) and the limit; a run
that stalls inside one ``AdvanceTo`` is stopped there by the budget monitor of
:mod:`aurv_drake.simulation`.  Every test is fast on the bounded code; the ones
whose input hung the old code run it in a subprocess with a timeout.
"""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from aurv_drake.loops import scenarios

from aurv_drake import simulation
from aurv_drake.model.controllers import FinLimits
from aurv_drake.model.parameters import HYDRODYNAMIC_COEFFICIENTS, InfanteParameters
from aurv_drake.loops.scenarios import (
    CircleScenario,
    DepthStepsScenario,
    IntegratorSettings,
    ScenarioError,
    SplineScenario,
    YawStepsScenario,
)
from aurv_drake.loops.scenario_files import load_scenario, scenario_from_dict
from aurv_drake.simulation import SimulationError, simulate

REPO = Path(__file__).resolve().parents[1]
#: A refusal's message stays short: the field, the shortened value and the limit on one line.
MAX_MESSAGE_CHARS = 300


def _refused(action, *fragments, error=ScenarioError, seconds: float = 2.0) -> str:
    """Run ``action``; it must raise ``error`` within ``seconds`` with a one-line message of at most
    MAX_MESSAGE_CHARS characters containing every fragment."""
    start = time.perf_counter()
    with pytest.raises(error) as caught:
        action()
    elapsed = time.perf_counter() - start
    message = str(caught.value)
    assert len(message) <= MAX_MESSAGE_CHARS, f"{len(message)} characters: {message[:200]}..."
    assert "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"
    assert elapsed < seconds, f"refused only after {elapsed:.2f} s: {message}"
    return message


def _run_isolated(code: str, timeout: float = 60.0) -> str:
    """stdout of ``code`` in a fresh interpreter of this checkout; fails (rather than hangs) on a timeout."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    try:
        done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                              timeout=timeout, cwd=REPO, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running after {timeout:g} s (a hang)")
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


# ---------------------------------------------------------------- the limits
def test_the_limits_are_named_constants_documented_in_one_place():
    limits = {"MAX_SAMPLES_PER_MISSION": 1_000_000, "MAX_SPLINE_COEFFICIENTS": 32, "MAX_REFERENCE_STEPS": 100,
              "MAX_YAML_BYTES": 2**20, "MAX_YAML_DEPTH": 10, "MAX_YAML_ALIASES": 32, "MAX_YAML_NODES": 20_000,
              "MAX_YAML_SCALAR_CHARS": 256, "MAX_REPORTED_VALUE_CHARS": 60}
    for name, value in limits.items():
        assert getattr(scenarios, name) == value
        assert name in scenarios.__doc__ and name in scenarios.__all__
    for name in ("MAX_STEPS_PER_SECOND", "WALL_CLOCK_BUDGET_S", "WALL_CLOCK_S_PER_SIMULATED_S"):
        assert name in simulation.__doc__ and name in simulation.__all__


def test_short_repr_never_expands_a_large_value():
    shared = ["lol"] * 9
    for _ in range(12):                      # 9**13 strings if expanded
        shared = [shared] * 9
    deep = []
    inner = deep
    for _ in range(100_000):
        inner.append([])
        inner = inner[0]
    start = time.perf_counter()
    for value in (shared, deep, 10**5000, "x" * 10**6, np.arange(1e6), {i: i for i in range(10**5)}):
        assert len(scenarios.short_repr(value)) <= scenarios.MAX_REPORTED_VALUE_CHARS
    assert time.perf_counter() - start < 1.0
    assert scenarios.short_repr(1e-06) == "1e-06" and scenarios.short_repr(["a"]) == "['a']"


# ---------------------------------------------------------------- scenario sizes
def test_samples_per_mission_are_bounded():
    """1e-6 s samples over 1e5 s asked for 1e11 samples (8.73 TiB); refused when the scenario is built."""
    text = "scenario: fig9_circle_3d\nduration_s: 1.0e5\nintegrator: {sample_period_s: 1.0e-6}\n"
    _refused(lambda: load_scenario(text), "CircleScenario.integrator.sample_period_s = 1e-06 s",
             "duration_s = 100000.0 s", "1e+11 samples", "1,000,000", "MAX_SAMPLES_PER_MISSION")
    _refused(lambda: DepthStepsScenario(duration_s=600.0, integrator=IntegratorSettings(sample_period_s=1e-4)),
             "DepthStepsScenario.integrator.sample_period_s", "6e+06 samples")
    assert CircleScenario(duration_s=1e5).duration_s == 1e5         # 2e5 samples at 0.5 s: allowed


def test_spline_coefficients_are_bounded():
    """10,000 coefficients passed the loader and then raised RecursionError in the compilation."""
    coefficients = ", ".join(["0.0", "1.0"] + ["1.0e-9"] * 9998)
    _refused(lambda: load_scenario(f"scenario: fig8_spline\nx_coefficients: [{coefficients}]\n"),
             "SplineScenario.x_coefficients has 10,000 entries", "([0.0, 1.0, 1e-09", "limit of 32",
             "MAX_SPLINE_COEFFICIENTS", seconds=5.0)
    limit = scenarios.MAX_SPLINE_COEFFICIENTS
    _refused(lambda: SplineScenario(y_coefficients=(0.0, 1.0) + (0.0,) * (limit - 1)),
             f"SplineScenario.y_coefficients has {limit + 1} entries")
    assert len(SplineScenario(x_coefficients=(0.0, 1.0) + (0.0,) * (limit - 2)).x_coefficients) == limit


def test_reference_steps_are_bounded():
    limit = scenarios.MAX_REFERENCE_STEPS
    steps = tuple((10.0 * i, 10.0 * (i + 1), 4.0) for i in range(limit + 1))
    _refused(lambda: DepthStepsScenario(depth_steps=steps, duration_s=steps[-1][1]),
             f"DepthStepsScenario.depth_steps has {limit + 1} entries", "MAX_REFERENCE_STEPS")
    _refused(lambda: YawStepsScenario(heading_steps=tuple((a, b, 0.5) for a, b, _ in steps)),
             "YawStepsScenario.heading_steps has")
    assert len(DepthStepsScenario(depth_steps=steps[:limit], duration_s=600.0).depth_steps) == limit


# ---------------------------------------------------------------- YAML files
def _laughs(levels: int) -> str:
    """The "billion laughs" file inside ``duration_s``: ``levels`` anchors of 9 aliases each."""
    anchors = ['&a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    anchors += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels)]
    return "scenario: fig9_circle_3d\nduration_s: [" + ", ".join(anchors) + "]\n"


def test_an_alias_bomb_is_refused_while_composing():
    """9**7 = 4.8e6 strings by aliases: the old loader built them and quoted them all in its message."""
    message = _refused(lambda: load_scenario(_laughs(7)), "duration_s[", seconds=1.0)
    assert "MAX_YAML_NODES" in message or "MAX_YAML_ALIASES" in message
    _refused(lambda: load_scenario("scenario: fig9_circle_3d\nduration_s: &a [1, *a]\n"), "recursive alias")
    chain = "".join(f"a{i}: &a{i} [*a{i - 1}]\n" for i in range(1, 8))      # a7: 10 levels, the limit
    _refused(lambda: load_scenario("scenario: fig9_circle_3d\na0: &a0 [1]\n" + chain + "duration_s: [*a7]\n"),
             "duration_s: with its aliases expanded the file nests deeper than the limit of 10 levels")
    many = ("scenario: fig8_spline\nx_coefficients: [&c 0.0, 1.0, " + ", ".join(["*c"] * 30)
            + "]\ny_coefficients: [*c, *c, *c]\n")
    _refused(lambda: load_scenario(many), "y_coefficients[2]: alias *c is one of more than the limit of 32 aliases",
             "MAX_YAML_ALIASES")
    shared = "scenario: fig9_circle_3d\nduration_s: &t 300.0\ntransient_s: *t\n"        # a plain alias: fine
    assert load_scenario(shared).transient_s == 300.0


def test_the_billion_laughs_file_ends_in_a_scenario_error_not_a_hang():
    """The 10-level file (3.5e9 strings): MemoryError after 40 s before; now refused at once."""
    out = _run_isolated(f"""
        import time
        from aurv_drake.loops.scenarios import ScenarioError
        from aurv_drake.loops.scenario_files import load_scenario
        start = time.perf_counter()
        try:
            load_scenario({_laughs(10)!r})
        except ScenarioError as error:
            print(f"refused in {{time.perf_counter() - start:.3f}} s: {{error}}")
        """)
    assert "refused in 0." in out and "duration_s[" in out and "MAX_YAML_" in out
    assert len(out) < MAX_MESSAGE_CHARS + 40


def test_an_expanded_file_over_the_node_limit_is_refused():
    """Counted while composing: a flat list of 30,000 numbers (60 kB, under the size limit; a 1 MiB file
    holds 500,000, half a minute of parsing) is refused at its 20,001st node, and 4 levels of 8 aliases
    (8**4 = 4096 nodes each) at the alias that passes it."""
    numbers = ",".join(["1"] * 30_000)
    _refused(lambda: load_scenario(f"scenario: fig8_spline\nx_coefficients: [{numbers}]\n"),
             "x_coefficients[", "more than the limit of 20,000 nodes", "MAX_YAML_NODES", seconds=4.0)
    anchors = ["&a0 [1, 1, 1, 1, 1, 1, 1, 1]"] + [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 8) + "]" for i in (1, 2, 3)]
    text = "scenario: fig8_spline\nx_coefficients: [" + ", ".join(anchors) + "]\ny_coefficients: [*a3, *a3, *a3, *a3]\n"
    _refused(lambda: load_scenario(text), "y_coefficients[", "MAX_YAML_NODES")


def test_file_size_is_checked_before_the_file_is_read(tmp_path, monkeypatch):
    """A 50 MB file was rejected only after 214 s of parsing; its size is now checked first."""
    from aurv_drake.loops import scenario_files

    path = tmp_path / "huge.yaml"
    with path.open("wb") as stream:
        stream.write(b"scenario: fig9_circle_3d\n")
        stream.truncate(50 * 2**20)              # sparse: 50 MiB on disk in no time
    monkeypatch.setattr(scenario_files, "_scenario_loader", lambda: pytest.fail("the file was parsed"))
    _refused(lambda: load_scenario(path), "huge.yaml", "52,428,800 bytes", "1,048,576 bytes", "1 MiB",
             "MAX_YAML_BYTES", "not read", seconds=0.5)
    text = "scenario: fig9_circle_3d\n" + "# padding\n" * 110_000          # 1.1 MB of text
    _refused(lambda: load_scenario(text), "MAX_YAML_BYTES", "not parsed", seconds=0.5)


def test_a_huge_integer_is_a_scenario_error():
    """A 400-digit integer gave OverflowError, a 5000-digit one Python's ValueError of int()."""
    for digits in (400, 5000):
        _refused(lambda: load_scenario("scenario: fig9_circle_3d\nduration_s: 1" + "0" * digits + "\n"),
                 "duration_s", f"a scalar of {digits + 1:,} characters", "('1000", "MAX_YAML_SCALAR_CHARS")
    _refused(lambda: DepthStepsScenario(duration_s=10**400), "DepthStepsScenario.duration_s",
             "<integer of about 401 digits>", "out of range", "<= 100000.0")
    _refused(lambda: scenario_from_dict({"scenario": "fig9_circle_3d", "radius_m": -10**400}),
             "CircleScenario.radius_m", "out of range")


def test_deep_nesting_is_a_scenario_error():
    """10,000 nested lists or mappings gave RecursionError."""
    _refused(lambda: load_scenario("scenario: fig9_circle_3d\nduration_s: " + "[" * 10_000 + "]" * 10_000 + "\n"),
             "duration_s[0][0]", "nesting deeper than the limit of 10 levels", "MAX_YAML_DEPTH")
    _refused(lambda: load_scenario("scenario: fig9_circle_3d\nduration_s: " + "{a: " * 5000 + "1" + "}" * 5000),
             "duration_s.a.a", "MAX_YAML_DEPTH")
    deep = []
    inner = deep
    for _ in range(100_000):
        inner.append([])
        inner = inner[0]
    _refused(lambda: CircleScenario(duration_s=deep), "CircleScenario.duration_s must be a number, got [[[[")
    _refused(lambda: CircleScenario(start_xyz_m=deep), "CircleScenario.start_xyz_m must have 3 entries")


def test_the_example_files_are_within_every_limit():
    for path in sorted((REPO / "scenarios").glob("*.yaml")):
        assert path.stat().st_size < scenarios.MAX_YAML_BYTES
        load_scenario(path)


# ---------------------------------------------------------------- plant parameters
@pytest.mark.parametrize("name, value", [("Iy", 1e-9), ("mass", 1e6), ("Iz", 200.0), ("mass", 100.0),
                                         ("Iy", 20000.0)])
def test_mass_and_inertias_stay_within_a_factor_of_infante(name, value):
    """Iy = 1e-9 passed validation before (and an inertia that small can stall the integrator)."""
    _refused(lambda: InfanteParameters(**{name: value}), f"InfanteParameters.{name} = {value!r}",
             "out of range: must be in [", "0.1x to 10x INFANTE's", "another vehicle", error=ValueError)


def test_the_range_limits_are_inclusive_and_arrays_are_reported_by_their_range():
    from aurv_drake.model.parameters import INFANTE_RIGID_BODY, RIGID_BODY_FACTOR_RANGE

    low, high = RIGID_BODY_FACTOR_RANGE
    for name, nominal in INFANTE_RIGID_BODY.items():
        InfanteParameters(**{name: low * nominal})
        InfanteParameters(**{name: high * nominal})
        assert getattr(InfanteParameters(), name) == nominal
    values = np.full(10_000, 1700.0)
    values[17] = 1.0
    _refused(lambda: InfanteParameters(Iy=values), "InfanteParameters.Iy = an array of 10000 values in [1, 1700]",
             error=ValueError)


def test_monte_carlo_draws_still_pass():
    """±20 % on every hydrodynamic coefficient (the Monte Carlo's batches, array-valued fields), the
    polytope corners of every pair and the robustness sweep's near-100 % factors."""
    from aurv_drake.fast.monte_carlo import factors_from_unit, unit_draws

    batch = InfanteParameters().scaled(factors_from_unit(unit_draws(2000, seed=7), 20.0))
    assert batch.Zwdot.shape == (2000,)
    for corner in (0.8, 1.2, 0.01, 1.99):
        InfanteParameters().scaled({name: corner for name in HYDRODYNAMIC_COEFFICIENTS})


# ---------------------------------------------------------------- no hangs
def _stiff_fins(duration_s: float = 20.0) -> DepthStepsScenario:
    """A valid scenario whose loop is stiff: a fin servo with a 10 µs time constant and no rate limit
    (RK3 then needs steps of about 25 µs: 2e5 per 5 s chunk, 100x the step budget)."""
    scenario = DepthStepsScenario(duration_s=duration_s)
    return dataclasses.replace(scenario, fins=FinLimits(time_constant_s=1e-5, max_rate_rad_s=None))


@pytest.mark.parametrize("fast", [True, False], ids=["our integrator", "drake simulator"])
def test_a_stiff_run_is_stopped_inside_the_chunk(fast):
    """The step budget was checked only after each 5 s AdvanceTo; now the run stops at the step that
    exceeds it, inside the first chunk, on either path: our integrator counts its own steps (fast=True),
    the budget monitor counts Drake's Simulator's (fast=False, the readable Diagram)."""
    message = _refused(lambda: simulate(_stiff_fins(), fast=fast), "fig5_depth_steps: integrator stalled at t = 0.0",
                       "2000", "5 s check interval (MAX_STEPS_PER_SECOND = 400)", "2001",
                       error=SimulationError, seconds=20.0)
    with pytest.raises(SimulationError) as caught:
        simulate(_stiff_fins(), fast=fast)
    assert type(caught.value).__name__ == "SimulationStalled" and str(caught.value) == message
    # 2001 steps of about 25 µs (the 10 µs servo): stopped near t = 0.05 s of the first 5 s chunk.
    stopped = float(re.search(r"stalled at t = ([-\d.e+]+) s", message).group(1))
    assert 0.0 < stopped < 0.5, message


def test_run_compiled_reports_a_stall_as_the_runs_error():
    """The callers of run_compiled (e.g. the disturbance study) get the stall in ChunkedRun.error."""
    from aurv_drake.fast.compiled import compile_loop
    from aurv_drake.loops.diagrams import scenario_loop

    scenario = _stiff_fins(10.0)
    start = time.perf_counter()
    times, states, outcome = simulation.run_compiled(compile_loop(scenario_loop(scenario)), scenario,
                                                     simulation.chunk_ends(10.0), lambda x, t, steps: False)
    assert time.perf_counter() - start < 20.0
    assert type(outcome.error).__name__ == "SimulationStalled" and outcome.error_time < 0.1
    assert outcome.steps == 2001 and times[-1] <= outcome.error_time


def test_the_hang_of_a_vanishing_pitch_inertia_is_stopped():
    """Iy - Mq̇ = 2e-9 kg m² (past the parameter validation): simulate hung in AdvanceTo (killed at 60 s).
    Both paths stop it at the step budget: our integrator and Drake's Simulator (its monitor)."""
    out = _run_isolated("""
        import time
        from aurv_drake.model.parameters import InfanteParameters
        from aurv_drake.loops.scenarios import DepthStepsScenario
        from aurv_drake.simulation import SimulationError, simulate
        p = InfanteParameters()
        object.__setattr__(p, "Iy", 1e-9)
        object.__setattr__(p, "Mqdot", -1e-9)
        for fast in (True, False):
            start = time.perf_counter()
            try:
                simulate(DepthStepsScenario(), parameters=p, fast=fast)
            except SimulationError as error:
                print(f"fast={fast} stopped in {time.perf_counter() - start:.1f} s: {type(error).__name__}: {error}")
        """)
    lines = out.splitlines()
    assert len(lines) == 2, out
    for fast, line in zip((True, False), lines):
        assert line.startswith(f"fast={fast} stopped in") and "SimulationStalled: fig5_depth_steps: integrator " \
            "stalled at t = " in line and "2000" in line and "5 s check interval" in line, line


def test_the_wall_clock_budget_stops_a_run(monkeypatch):
    """Only Drake's Simulator has the wall-clock monitor (fast=False); our integrator is bounded by its step
    budget alone."""
    monkeypatch.setattr(simulation, "WALL_CLOCK_BUDGET_S", 0.0, raising=False)
    monkeypatch.setattr(simulation, "WALL_CLOCK_S_PER_SIMULATED_S", 0.0, raising=False)
    _refused(lambda: simulate(DepthStepsScenario(duration_s=60.0), fast=False),
             "fig5_depth_steps: run stalled at t = ", "of 60 s", "wall-clock time exceed the budget of 0 s",
             error=SimulationError, seconds=20.0)


def test_the_budgets_scale_with_the_mission():
    assert simulation.wall_clock_budget_s(600.0) == pytest.approx(120.0)
    assert simulation.wall_clock_budget_s(1e5) > 1e3


def test_the_monitor_changes_no_number(monkeypatch):
    """Drake's Simulator with the budget monitor and without it (set_monitor a no-op): the same steps and
    the same samples, bit for bit."""

    class Unmonitored(simulation.Simulator):
        def set_monitor(self, monitor):
            pass

        def clear_monitor(self):
            pass

    monitored = simulate(CircleScenario(duration_s=100.0), fast=False)
    monkeypatch.setattr(simulation, "Simulator", Unmonitored)
    calls = []
    original = simulation._BudgetMonitor.__call__
    monkeypatch.setattr(simulation._BudgetMonitor, "__call__", lambda self, context: calls.append(1) or
                        original(self, context))
    unmonitored = simulate(CircleScenario(duration_s=100.0), fast=False)
    assert not calls                                  # the monitor was not called ...
    assert monitored.steps == unmonitored.steps       # ... and the run is the same
    np.testing.assert_array_equal(monitored.time, unmonitored.time)
    assert monitored.series.keys() == unmonitored.series.keys()
    for name in monitored.series:
        np.testing.assert_array_equal(monitored.series[name], unmonitored.series[name], err_msg=name)


def test_our_integrator_and_drakes_simulator_give_the_same_samples_to_the_integration_error():
    """The fast path (our RK3, no monitor) and Drake's Simulator (RK3, the monitor) at the same settings:
    the same sample times, about the same steps, every series within the integration error at the
    scenarios' target accuracy (tests/test_missions.py compares every scenario's metrics with a reference)."""
    ours = simulate(CircleScenario(duration_s=100.0))
    drake = simulate(CircleScenario(duration_s=100.0), fast=False)
    np.testing.assert_allclose(ours.time, drake.time, rtol=1e-15, atol=0)
    assert abs(ours.steps - drake.steps) <= 0.05 * drake.steps, (ours.steps, drake.steps)
    assert ours.series.keys() == drake.series.keys()
    # Bound: the target accuracy (1e-5, an absolute error per step in the states' units).  Measured at the
    # former default 1e-3, largest |ours - drake| over the samples: 5.6e-5 rad (rudder angle), 6.8e-6 m/s
    # (sway), 6.0e-6 m (y), 1.4e-6 m (depth); 205 steps on either path.
    accuracy = CircleScenario().integrator.target_accuracy
    for name in ours.series:
        np.testing.assert_allclose(ours.series[name], drake.series[name], rtol=0, atol=accuracy, err_msg=name)
    assert max(np.max(np.abs(ours.series[n] - drake.series[n])) for n in ours.series) > 0.0     # two integrators


def test_a_monitored_run_leaves_no_simulator_behind(monkeypatch):
    """The monitor holds the Simulator's integrator: it is cleared after the run, or every run would
    keep its Simulator alive (a reference cycle through C++ that the garbage collector cannot see)."""
    import gc
    import weakref

    monitors = []
    original = simulation._BudgetMonitor.__init__

    def init(self, *args):
        original(self, *args)
        monitors.append(weakref.ref(self))

    monkeypatch.setattr(simulation._BudgetMonitor, "__init__", init)
    simulate(DepthStepsScenario(duration_s=20.0), fast=False)      # Drake's Simulator: the monitored path
    with pytest.raises(SimulationError):
        simulate(_stiff_fins(10.0), fast=False)
    gc.collect()
    assert len(monitors) == 2 and all(ref() is None for ref in monitors)
