"""Simulate the scenarios of Figs. 5-9: the fast path or Drake's ``Simulator``.

:func:`simulate` runs one scenario with one inner controller on

* the fast path (``fast=True``, the default): the Diagram compiled
  (:func:`aurv_drake.fast.compiled.compile_loop`) into a numba kernel of ẋ, integrated by our
  error-controlled RK3 (:mod:`aurv_drake.fast.missions`); the series come from the compiled outputs
  of the same Diagram.  Another ``IntegratorSettings.scheme`` runs the compiled loop on Drake's
  ``Simulator`` as a ``SymbolicVectorSystem``.  Nothing else chooses: no timing, no cache state;
* the readable path (``fast=False``): the Diagram of named systems on Drake's ``Simulator``,
  with one ``VectorLogSink`` per logged output port.

Both use the scenario's :class:`~aurv_drake.loops.scenarios.IntegratorSettings`
(default: error-controlled RK3, target accuracy 1e-5, maximum step 0.5 s,
samples every 0.5 s) and agree to the integration error
(``tests/test_missions.py``).

Failures never yield a result: the run is checked every :data:`CHECK_INTERVAL_S`
simulated seconds for non-finite values and the
:class:`~aurv_drake.loops.scenarios.SafetyBounds` (|θ|, depth, |q|, |r|); the
complete series are checked again at the end, including |fin| against the fin
limit.  Any violation raises :class:`SimulationDiverged` with the time and the
quantity (an integrator failure is re-raised as one too).  So no figure can be
drawn from a failed run.

No run can hang.  Each chunk of :data:`CHECK_INTERVAL_S` has a step budget of
:data:`MAX_STEPS_PER_SECOND` x :data:`CHECK_INTERVAL_S` = 2000 steps (the runs
of the study take at most about 85): more means an integrator stalled on
chattering or a stiff divergence, and the run stops with
:class:`SimulationStalled` at that step (our integrator counts the steps
itself; on Drake's ``Simulator`` a monitor, ``Simulator.set_monitor``, counts
them and also watches the wall-clock budget :func:`wall_clock_budget_s`:
:data:`WALL_CLOCK_BUDGET_S` + :data:`WALL_CLOCK_S_PER_SIMULATED_S` x duration).
The monitor changes no step and no sample and costs about 3 µs per step.
"""

from __future__ import annotations

import math
import time as _time
import warnings
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from aurv_drake.design.gains import paper_gains, proposed_gains
from aurv_drake.fast.compiled import compile_loop, diagram_state_names
from aurv_drake.fast.missions import COMPLETED, STALLED, STATUS_TEXT, loop_kernel, run_mission
from aurv_drake.loops import registry
from aurv_drake.loops.diagrams import ControllerSpec, ScenarioLoop, controller_systems, scenario_loop
from aurv_drake.loops.health import HealthCheck
from aurv_drake.model.ops import NUMPY
from aurv_drake.model.parameters import InfanteParameters
from aurv_drake.loops.scenarios import CircleScenario

__all__ = [
    "CHECK_INTERVAL_S",
    "MAX_STEPS_PER_SECOND",
    "chunk_ends",
    "ChunkedRun",
    "run_compiled",
    "SimulationError",
    "SimulationDiverged",
    "SimulationStalled",
    "WALL_CLOCK_BUDGET_S",
    "WALL_CLOCK_S_PER_SIMULATED_S",
    "wall_clock_budget_s",
    "SimulationResult",
    "SlowPathWarning",
    "simulate",
    "check_result",
    "paper_gains",
    "proposed_gains",
    "FIN_TOLERANCE_RAD",
    "path_geometry",
    "path_following_jacobian",
    "path_following_max_real_part",
]

#: Simulated seconds between health checks of a running simulation.
CHECK_INTERVAL_S = 5.0
#: Step budget [steps per simulated second]: more integrator steps per simulated second (counted per
#: check interval) means a stalled run.  The runs of the study take at most 17 (85 steps in a 5 s chunk:
#: Figs. 5-9 with every controller and both fin models, the disturbance runs), 2 of them for the samples.
MAX_STEPS_PER_SECOND = 400.0
_STEP_BUDGET = MAX_STEPS_PER_SECOND * CHECK_INTERVAL_S      # per chunk
#: Wall-clock budget of one mission on Drake's Simulator, fixed part [s] (building, initializing and
#: the checks of a short mission; on a loaded machine).
WALL_CLOCK_BUDGET_S = 60.0
#: Wall-clock budget of one mission, part per simulated second [s/s].  The slowest mission measured
#: (the readable path of an ANFSMC loop, 600 s of Fig. 9) takes about 5 s, 0.008 s/s: the budget
#: (120 s for 600 s) leaves a factor of about 20 for a loaded machine.
WALL_CLOCK_S_PER_SIMULATED_S = 0.1
#: Monitor calls between two readings of the clock (a reading costs about as much as the call).
_CLOCK_EVERY = 64
#: Slack on the fin limit in the final check: the servo state may overshoot
#: its clip by the integration error (target accuracy 1e-5 by default, at most 1e-3 in the tests).
FIN_TOLERANCE_RAD = 1e-3


class SimulationError(RuntimeError):
    """A simulation could not be completed (integrator failure)."""


class SimulationDiverged(SimulationError):
    """The state became non-finite or left the physical bounds of the scenario.

    ``time`` [s]: when it was detected (None if unknown)."""

    def __init__(self, message: str, time: float | None = None):
        super().__init__(message)
        self.time = None if time is None else float(time)


class SimulationStalled(SimulationDiverged):
    """A run exceeded its step budget (an integrator stalled on chattering or a stiff divergence) or its
    wall-clock budget, and was stopped at that step (module docstring)."""


def wall_clock_budget_s(duration_s: float) -> float:
    """The wall-clock budget [s] of a mission of ``duration_s`` simulated seconds."""
    return WALL_CLOCK_BUDGET_S + WALL_CLOCK_S_PER_SIMULATED_S * float(duration_s)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Named time series of one run.

    Attributes
    ----------
    scenario : the scenario dataclass that was run.
    controller : label of the inner controller(s).
    time : (n,) sample times [s].
    series : ``{name: (n,) array}``, names as in
        :attr:`aurv_drake.loops.diagrams.ScenarioLoop.series` (``depth``,
        ``stern_angle``, ``cross_track_error`` ...).
    fast : which path produced it.
    steps : integrator steps taken.
    wall_time_s : wall-clock time of the run.
    """

    scenario: object
    controller: str
    time: np.ndarray
    series: Mapping[str, np.ndarray]
    fast: bool
    steps: int
    wall_time_s: float
    state: np.ndarray | None = field(default=None, repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.series[name]
        except KeyError:
            raise KeyError(f"no series {name!r}; available: {sorted(self.series)}") from None

    def as_dict(self) -> dict[str, np.ndarray]:
        """``{"time": ..., **series}``."""
        return {"time": self.time, **self.series}


# ---------------------------------------------------------------- building
def _config(settings) -> SimulatorConfig:
    return SimulatorConfig(integration_scheme=settings.scheme, max_step_size=settings.max_step_s,
                           accuracy=settings.target_accuracy, use_error_control=True)


def chunk_ends(duration_s: float, interval_s: float = CHECK_INTERVAL_S) -> list[float]:
    """The times a run is checked at: every ``interval_s`` [s] and at ``duration_s``."""
    ends, t = [], 0.0
    while t < duration_s:
        t = min(duration_s, t + interval_s)
        ends.append(t)
    return ends


@dataclass(frozen=True)
class ChunkedRun:
    """How a run in chunks ended: its integrator ``steps``; the chunk end at which its check stopped it
    (``stopped_at``), or the ``error`` that ended it at ``error_time`` (Drake's integrator error, or the
    :class:`SimulationStalled` of the budget monitor); both None: it ran to the end."""

    steps: int
    stopped_at: float | None = None
    error: BaseException | None = None
    error_time: float | None = None


class _BudgetMonitor:
    """The monitor of a run on Drake's ``Simulator`` (``Simulator.set_monitor``): after every step,
    the steps of the current chunk against the step budget and the elapsed time against the mission's
    wall-clock budget; the first excess stops the run there (``EventStatus.ReachedTermination``) and
    is kept in :attr:`stall`.

    Cheap: it counts its own calls (one per step at most, so the steps of a chunk never exceed them)
    and reads the integrator's step count only once they exceed the budget, the clock every
    :data:`_CLOCK_EVERY` calls.
    """

    def __init__(self, simulator: Simulator, label: str, duration_s: float):
        self._integrator = simulator.get_integrator()
        self._system = simulator.get_system()
        self._label = label
        self._duration_s = float(duration_s)
        self.wall_budget_s = wall_clock_budget_s(duration_s)
        self._started = _time.perf_counter()
        self._deadline = self._started + self.wall_budget_s
        self.stall: SimulationStalled | None = None
        self._all_calls = 0
        self.start_chunk(0, 0.0)

    def start_chunk(self, steps: int, t: float) -> None:
        """The next chunk starts at ``t`` after ``steps`` integrator steps."""
        self._chunk_steps, self._chunk_time, self._calls = steps, t, 0

    def __call__(self, context):
        self._calls += 1
        self._all_calls += 1
        if self._calls > _STEP_BUDGET:
            steps = self._integrator.get_num_steps_taken()
            if steps - self._chunk_steps > _STEP_BUDGET:
                return self._stop(context, steps, (
                    f"integrator stalled at t = {context.get_time():.6g} s: {steps - self._chunk_steps} steps "
                    f"since t = {self._chunk_time:g} s exceed the step budget of {_STEP_BUDGET:g} per "
                    f"{CHECK_INTERVAL_S:g} s check interval (MAX_STEPS_PER_SECOND = {MAX_STEPS_PER_SECOND:g}); "
                    f"chattering or a stiff divergence"))
        if not self._all_calls % _CLOCK_EVERY and _time.perf_counter() > self._deadline:
            steps = self._integrator.get_num_steps_taken()
            return self._stop(context, steps, (
                f"run stalled at t = {context.get_time():.6g} s of {self._duration_s:g} s: "
                f"{_time.perf_counter() - self._started:.1f} s of wall-clock time exceed the budget of "
                f"{self.wall_budget_s:g} s for this mission (WALL_CLOCK_BUDGET_S + WALL_CLOCK_S_PER_SIMULATED_S "
                f"x duration)"))
        return None

    def _stop(self, context, steps: int, cause: str):
        self.stall = SimulationStalled(f"{self._label}: {cause}; {steps} steps in all", context.get_time())
        return EventStatus.ReachedTermination(self._system, str(self.stall))


def _advance(simulator: Simulator, ends: Sequence[float], state_of_context: Callable,
             stop: Callable[[np.ndarray, float, int], bool], label: str = "run") -> ChunkedRun:
    """Initialize, then AdvanceTo each of ``ends``; after each, ``stop(x, t, steps in the chunk)``
    (True: stop there; it may also raise).  The budget monitor (:class:`_BudgetMonitor`, ``label``
    names the run) watches every step."""
    integrator = simulator.get_mutable_integrator()
    monitor = _BudgetMonitor(simulator, label, ends[-1] if len(ends) else 0.0)
    simulator.set_monitor(monitor)
    try:
        return _advance_monitored(simulator, integrator, monitor, ends, state_of_context, stop)
    finally:
        # The monitor holds the simulator's integrator and system: a cycle through C++ that Python's
        # garbage collector cannot see (every run would leak its Simulator).
        simulator.clear_monitor()


def _advance_monitored(simulator, integrator, monitor: _BudgetMonitor, ends, state_of_context, stop) -> ChunkedRun:
    def failed(error: BaseException) -> ChunkedRun:
        return ChunkedRun(integrator.get_num_steps_taken(), error=error, error_time=simulator.get_context().get_time())

    try:
        simulator.Initialize()
    except (RuntimeError, ValueError) as error:
        return failed(error)
    steps_before = 0
    for t in ends:
        monitor.start_chunk(steps_before, simulator.get_context().get_time())
        try:
            simulator.AdvanceTo(t)
        except (RuntimeError, ValueError) as error:
            return failed(error)
        if monitor.stall is not None:
            return failed(monitor.stall)
        steps = integrator.get_num_steps_taken()
        if stop(state_of_context(), t, steps - steps_before):
            return ChunkedRun(steps, stopped_at=t)
        steps_before = steps
    return ChunkedRun(integrator.get_num_steps_taken())


def _run_on_simulator(compiled, scenario, ends: Sequence[float], stop: Callable) -> tuple[np.ndarray, np.ndarray, ChunkedRun]:
    """:func:`run_compiled` on Drake's ``Simulator`` (the loop's ``SymbolicVectorSystem``)."""
    settings = scenario.integrator
    builder = DiagramBuilder()
    system = builder.AddSystem(compiled.symbolic_system())
    logger = LogVectorOutput(system.get_output_port(), builder, settings.sample_period_s)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(_config(settings), simulator)
    context = simulator.get_mutable_context()
    context.SetContinuousState(compiled.initial_state)
    state_vector = context.get_continuous_state_vector()
    outcome = _advance(simulator, ends, state_vector.CopyToVector, stop, scenario.name)
    log = logger.FindLog(context)
    return log.sample_times().copy(), log.data().copy(), outcome


def run_compiled(compiled, scenario, ends: Sequence[float], stop: Callable[[np.ndarray, float, int], bool]
                 ) -> tuple[np.ndarray, np.ndarray, ChunkedRun]:
    """Run the compiled loop ``compiled`` of ``scenario`` from its initial state in the chunks ending at
    ``ends`` (:func:`chunk_ends`), under ``scenario.integrator``.

    The ``runge_kutta3`` scheme runs on our integrator (:func:`aurv_drake.fast.missions.run_mission`),
    any other on Drake's ``Simulator``.  After each chunk ``stop(x, t, steps)`` sees the state, the time
    and the chunk's integrator steps; it returns True to stop the run there (or raises).

    Returns
    -------
    (times, states, outcome) : the sample times, the sampled states (state × sample) up to where the run
        ended, and a :class:`ChunkedRun`.
    """
    settings = scenario.integrator
    if settings.scheme != "runge_kutta3":
        return _run_on_simulator(compiled, scenario, ends, stop)
    rhs, constants = loop_kernel(compiled)
    run = run_mission(rhs, constants, compiled.initial_state, ends, sample_period_s=settings.sample_period_s,
                      max_step_s=settings.max_step_s, target_accuracy=settings.target_accuracy,
                      max_steps_per_chunk=_STEP_BUDGET)
    steps = 0
    for t, x, chunk_steps in zip(ends, run.chunk_states, run.chunk_steps):
        steps += int(chunk_steps)
        if stop(x, t, int(chunk_steps)):
            kept = run.times <= t
            return run.times[kept], run.states[:, kept], ChunkedRun(steps, stopped_at=t)
    if run.status == COMPLETED:
        return run.times, run.states, ChunkedRun(run.steps)
    if run.status == STALLED:
        error = SimulationStalled(
            f"{scenario.name}: integrator stalled at t = {run.stop_time:.6g} s: more than {_STEP_BUDGET:g} steps "
            f"in a {CHECK_INTERVAL_S:g} s check interval (MAX_STEPS_PER_SECOND = {MAX_STEPS_PER_SECOND:g}); "
            f"chattering or a stiff divergence; {run.steps} steps in all", run.stop_time)
    else:
        error = SimulationDiverged(f"{scenario.name}: integration failed at t = {run.stop_time:.2f} s: "
                                   f"{STATUS_TEXT[run.status]}", run.stop_time)
    return run.times, run.states, ChunkedRun(run.steps, error=error, error_time=run.stop_time)


def _checks(health: HealthCheck, scenario) -> Callable[[np.ndarray, float, int], bool]:
    """The checks after a chunk ending at ``t`` in state ``x`` that took ``steps`` integrator steps."""

    def check(x: np.ndarray, t: float, steps: int) -> bool:
        problem = health.violation(x, t)
        if problem is not None:
            raise SimulationDiverged(f"{scenario.name}: {problem}", t)
        if steps > _STEP_BUDGET:   # the budget monitor stops such a chunk first; kept as a second guard
            raise SimulationDiverged(
                f"{scenario.name}: integrator stalled ({steps} steps in "
                f"{CHECK_INTERVAL_S:g} s before t = {t:.2f} s; chattering or a stiff divergence)", t)
        return False

    return check


def _raise_on_error(outcome: ChunkedRun, scenario) -> None:
    if isinstance(outcome.error, SimulationError):      # the budget monitor's, complete
        raise outcome.error
    if outcome.error is not None:
        raise SimulationDiverged(f"{scenario.name}: integration failed at t = {outcome.error_time:.2f} s: "
                                 f"{outcome.error}", outcome.error_time) from outcome.error


def check_result(result: SimulationResult) -> SimulationResult:
    """Check every sample of a run against the scenario's bounds; raise :class:`SimulationDiverged`."""
    scenario = result.scenario
    bounds, fins = scenario.bounds, scenario.fins
    for name, values in result.series.items():
        if not np.all(np.isfinite(values)):
            first = result.time[np.flatnonzero(~np.isfinite(values))[0]]
            raise SimulationDiverged(f"{scenario.name}: series {name!r} non-finite from t = {first:.2f} s", first)
    checks = [("pitch", bounds.max_abs_pitch_rad), ("pitch_rate", bounds.max_abs_rate_rad_s),
              ("yaw_rate", bounds.max_abs_rate_rad_s),
              ("stern_angle", fins.max_angle_rad + FIN_TOLERANCE_RAD),
              ("rudder_angle", fins.max_angle_rad + FIN_TOLERANCE_RAD)]
    for name, limit in checks:
        if name in result.series:
            values = np.abs(result.series[name])
            if np.any(values > limit):
                first = result.time[np.flatnonzero(values > limit)[0]]
                raise SimulationDiverged(f"{scenario.name}: |{name}| exceeds {limit:g} at t = {first:.2f} s", first)
    if "depth" in result.series:
        depth = result.series["depth"]
        outside = (depth < bounds.min_depth_m) | (depth > bounds.max_depth_m)
        if np.any(outside):
            first = result.time[np.flatnonzero(outside)[0]]
            raise SimulationDiverged(f"{scenario.name}: depth outside [{bounds.min_depth_m}, "
                                     f"{bounds.max_depth_m}] m at t = {first:.2f} s", first)
    return result


def _series(loop: ScenarioLoop, outputs: Mapping[str, object], n: int) -> dict[str, np.ndarray]:
    result = {}
    for name, (port, index) in loop.series.items():
        values = np.asarray(outputs[port][index], dtype=float)
        result[name] = np.broadcast_to(values, (n,)).copy()
    return result


def _loop_kwargs(scenario, exported_input_values) -> dict:
    if not exported_input_values:
        return {}
    if set(exported_input_values) != {"current"} or not isinstance(scenario, CircleScenario):
        raise ValueError(f"exported inputs: only 'current' of the Fig. 9 vehicle is supported, got "
                         f"{sorted(exported_input_values)} for {scenario.name}")
    from aurv_drake.model.disturbances import CurrentSettings

    return {"current": CurrentSettings(constant=tuple(float(v) for v in exported_input_values["current"]))}


# ---------------------------------------------------------------- simulate
class SlowPathWarning(UserWarning):
    """A controller that does not convert to symbolic runs on Drake's ``Simulator`` instead of the fast path."""


def _blockers(systems: Mapping[str, object]) -> str:
    """The systems of ``systems`` (``{name: system}``) that do not convert to symbolic, as text."""
    names = [f"{name} ({type(system).__name__})" for name, system in systems.items()
             if system.ToSymbolicMaybe() is None]
    return ", ".join(names) or "none of its systems"


def _symbolic_or_warn(systems: Mapping[str, object]) -> bool:
    """True if every controller of ``systems`` (``{plane: system}``) converts to symbolic; else warn (one
    line naming them and how to make them fast) and return False: the run goes to Drake's ``Simulator``."""
    slow = {plane: system for plane, system in systems.items() if system.ToSymbolicMaybe() is None}
    if not slow:
        return True
    warnings.warn(
        f"controller {_blockers(slow)} does not convert to symbolic, so it runs on Drake's Simulator (slower); "
        "for the compiled fast path write it as a templated LeafSystem (pydrake.systems.scalar_conversion."
        "TemplateSystem, see examples/own_controller.py)", SlowPathWarning, stacklevel=3)
    return False


def simulate(scenario, controller: ControllerSpec = None, *, fast: bool = True, label: str = "",
             parameters: InfanteParameters | None = None,
             exported_input_values: Mapping[str, Sequence[float]] | None = None,
             check: bool = True, loop: ScenarioLoop | None = None) -> SimulationResult:
    """Run ``scenario`` with the inner ``controller`` and return its named time series.

    Parameters
    ----------
    scenario : a scenario of :mod:`aurv_drake.loops.scenarios`.
    controller : a Drake system, a factory ``plane -> system`` or ``{plane: ...}``
        (the interface of :mod:`aurv_drake.model.controllers`), e.g.
        ``gain_controllers({"vertical": K_v, "horizontal": K_h})``; or a name of
        :mod:`aurv_drake.loops.registry` (``"anfsmc"``, ``"corrected"`` ...) or an external spec
        ``"module:callable"`` / ``"file.py:callable"`` (the callable is the factory); default:
        the proposed robust state feedback.
    fast : the compiled path (default; module docstring) or the readable Diagram on Drake's ``Simulator``.
        A controller that does not convert to symbolic (a float-only ``LeafSystem``) runs on the
        readable path with a :class:`SlowPathWarning`.
    label : controller label stored in the result.
    parameters : plant coefficients (default: nominal INFANTE).
    exported_input_values : ``{"current": [c_x, c_y, c_z]}``, a constant
        current on the Fig. 9 vehicle (m/s).
    check : check bounds on the complete series (on by default).
    loop : an already built :class:`~aurv_drake.loops.diagrams.ScenarioLoop` of
        ``scenario`` (then ``controller``, ``parameters`` and
        ``exported_input_values`` are not used), e.g. with disturbances.

    Raises
    ------
    SimulationDiverged
        Non-finite state, a bound of ``scenario.bounds`` or the fin limit
        exceeded, an integrator failure; its subclass :class:`SimulationStalled`
        for a run stopped by its step or wall-clock budget (module docstring).
    """
    start = _time.perf_counter()
    if loop is None:
        if isinstance(controller, str):
            entry = registry.controller(controller)
            controller, scenario, label = entry.factory(), entry.scenario(scenario), label or entry.name
        if fast:
            controller = controller_systems(scenario, controller)
            fast = _symbolic_or_warn(controller)
        loop = scenario_loop(scenario, controller, parameters, export_series=not fast,
                             **_loop_kwargs(scenario, exported_input_values))
    elif fast and loop.diagram.ToSymbolicMaybe() is None:
        raise ValueError(f"{scenario.name}: the loop does not convert to symbolic ({_blockers(loop.systems)}): "
                         "run it with fast=False, or pass the controller instead of a built loop")
    settings = scenario.integrator
    if fast:
        compiled = compile_loop(loop)
        health = HealthCheck(compiled.state_names, scenario.bounds)
        times, states, outcome = run_compiled(compiled, scenario, chunk_ends(scenario.duration_s),
                                              _checks(health, scenario))
        _raise_on_error(outcome, scenario)
        steps = outcome.steps
        series = _series(loop, compiled.outputs(times, states), times.size)
    else:
        health = HealthCheck(diagram_state_names(loop.diagram), scenario.bounds)
        builder = DiagramBuilder()
        inner = builder.AddNamedSystem(scenario.name, loop.diagram)
        for port in loop.logged_ports:
            if not inner.HasOutputPort(port):
                raise ValueError(f"the readable path needs the loop built with export_series=True ({port!r})")
        loggers = {port: LogVectorOutput(inner.GetOutputPort(port), builder, settings.sample_period_s)
                   for port in loop.logged_ports}
        diagram = builder.Build()
        simulator = Simulator(diagram)
        ApplySimulatorConfig(_config(settings), simulator)
        context = simulator.get_mutable_context()
        inner_context = inner.GetMyMutableContextFromRoot(context)
        outcome = _advance(simulator, chunk_ends(scenario.duration_s),
                           lambda: inner_context.get_continuous_state_vector().CopyToVector(),
                           _checks(health, scenario), scenario.name)
        _raise_on_error(outcome, scenario)
        steps = outcome.steps
        outputs = {}
        for port, logger in loggers.items():
            log = logger.FindLog(context)
            times = log.sample_times().copy()
            outputs[port] = log.data().copy()
        series = _series(loop, outputs, times.size)
        states = None
    result = SimulationResult(scenario=scenario, controller=label, time=times, series=series, fast=fast,
                              steps=steps, wall_time_s=_time.perf_counter() - start, state=states)
    return check_result(result) if check else result


def path_geometry(scenario, result: SimulationResult | None = None, num: int = 600) -> dict[str, np.ndarray] | None:
    """The desired path of a path scenario for plotting: ``{"x", "y"[, "z"]}`` [m, NED].

    Fig. 9: the whole circle at the commanded depth.  Fig. 8: the quartic from
    c_a(0) to the path parameter reached at the end of ``result`` (default
    c = 150 without a result).  ``None`` for the scenarios without a path.
    """
    from aurv_drake.model.paths import CirclePath, PolynomialPath
    from aurv_drake.loops.scenarios import SplineScenario

    if isinstance(scenario, CircleScenario):
        path = CirclePath(scenario.radius_m, scenario.circle_rate)
        c = np.linspace(0.0, 2 * math.pi / scenario.circle_rate, num)
        x, y = path.position(c, NUMPY)
        return {"x": np.asarray(x), "y": np.asarray(y), "z": np.full(num, scenario.depth_m)}
    if isinstance(scenario, SplineScenario):
        path = PolynomialPath(scenario.x_coefficients, scenario.y_coefficients)
        end = float(result["path_parameter"][-1]) if result is not None else 150.0
        c = np.linspace(scenario.initial_path_parameter, end, num)
        x, y = path.position(c, NUMPY)
        return {"x": np.asarray(x), "y": np.asarray(y)}
    return None


# ---------------------------------------------------------------- paper-gain investigation
def path_following_jacobian(controller: ControllerSpec, heading_gain: float, fins=None,
                            look_ahead: float | None = None, speed: float | None = None,
                            parameters: InfanteParameters | None = None):
    """Jacobian of the horizontal path-following loop on a straight path (exact, AutoDiff).

    The loop of Fig. 8 (guidance (35)-(36), yaw backstepping (29), inner
    controller, fin servo, horizontal plant) on the path y = 0 along x, with
    the vehicle on the path at rest (v = r = δ = 0, ψ = 0).  Along a straight
    path the loop is invariant to a common shift of x and c_a, so the
    Jacobian is the same at every point of the nominal motion; it has one
    structural zero eigenvalue (that shift).

    Returns
    -------
    A : (n, n) array
    state_names : tuple of str
    """
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

    from aurv_drake.loops.scenarios import SplineScenario

    kwargs = {} if fins is None else {"fins": fins}
    if look_ahead is not None:
        kwargs["look_ahead_m"] = look_ahead
    if speed is not None:
        kwargs["speed_m_s"] = speed
    scenario = SplineScenario(x_coefficients=(0.0, 1.0), y_coefficients=(0.0, 0.0), start_xy_m=(0.0, 0.0),
                              initial_heading_rad=0.0, heading_gain_per_s=heading_gain, **kwargs)
    loop = scenario_loop(scenario, controller, parameters)
    autodiff = loop.diagram.ToAutoDiffXd()
    context = autodiff.CreateDefaultContext()
    x0 = loop.diagram.CreateDefaultContext().get_continuous_state_vector().CopyToVector()
    context.SetContinuousState(InitializeAutoDiff(x0).ravel())
    xdot = autodiff.EvalTimeDerivatives(context).CopyToVector()
    return ExtractGradient(np.array(list(xdot), dtype=object)), diagram_state_names(loop.diagram)


def path_following_max_real_part(controller: ControllerSpec, heading_gain: float, fins=None, **kwargs) -> float:
    """Largest real part of the eigenvalues of :func:`path_following_jacobian`, the structural zero excluded."""
    A, _ = path_following_jacobian(controller, heading_gain, fins, **kwargs)
    eigenvalues = np.linalg.eigvals(A)
    eigenvalues = eigenvalues[np.abs(eigenvalues) > 1e-9]
    return float(eigenvalues.real.max())
