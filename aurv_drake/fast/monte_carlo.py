"""Monte Carlo over hydrodynamic coefficients: fixed-step batch integration and mission metrics.

Thousands of 600 s missions must take seconds, so the scenario's Diagram is compiled once
(:func:`aurv_drake.fast.compiled.compile_loop`) with the plant's numeric parameters as batch
parameters: every draw is a column of a parameter table (state ``(num_states, batch)``,
coefficients ``(26, batch)``) and nothing is rebuilt per draw.

* :func:`integrate_fixed_step`: RK3 or RK4 with a fixed step, cheaper than error control (where the
  hardest draw sets every step) but it must be *stable* for every draw.  :func:`choose_step` takes the
  eigenvalues of each draw's closed-loop Jacobian at the initial state, where these loops are stiffest
  (|λ| ≈ 4-5.5 1/s for the state feedbacks within ±20 %, ≈ 5.7-7 1/s with ANFSMC's boundary layer),
  and returns the cheapest (method, h = 0.5 s / k) that damps every mode the step does not resolve: RK3
  or RK4 at 0.5 s for the state feedbacks, RK3 at 0.25 s for ANFSMC.  Against Drake's RK5 at accuracy
  1e-7 the metrics agree to ~1e-3 (state feedback) and ~4e-3 (ANFSMC).  Draws that leave the
  :class:`~aurv_drake.loops.scenarios.SafetyBounds` are frozen at their last valid state and flagged.
* :class:`MissionMetrics`: on-line metrics at every step (no time series is stored), with the
  definitions of :mod:`aurv_drake.loops.mission_metrics` and
  :data:`~aurv_drake.loops.metrics.METRIC_DEFINITIONS`; integrals are trapezoidal on the step grid.
* :func:`run_batch_job`: picklable job specs.  A job's step is chosen once for the whole job
  (:func:`job_step_passes` per chunk, combined by AND) and every operation on a draw is elementwise,
  so a draw's numbers depend neither on its chunk nor on the number of processes
  (:mod:`study.montecarlo.engine` relies on this and tests it).  A ``"gains"`` job with K of shape
  (n, batch) makes K a batch parameter too; everything else a job flies is built into the compiled
  loop and part of its cache key (:func:`loop_key`).
* :func:`unit_draws` / :func:`factors_from_unit`,
  seeded draws that any range of which is generated on its own, bit for bit.
"""

from __future__ import annotations

import math
import pickle
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Callable, Mapping, Sequence

import numpy as np

from aurv_drake.fast.compiled import CompiledLoop
from aurv_drake.loops import registry
from aurv_drake.model.corrected import DEFAULT_MAX_YAW_RATE
from aurv_drake.fast.integration import (  # noqa: F401 (re-exported)
    _STAGES,
    choose_step,
    closed_loop_eigenvalues,
    integrate_fixed_step,
    stability_function,
    stable_candidates,
    step_candidates,
    step_from_passes,
)
from aurv_drake.loops.metrics import MISSION_METRIC_NAMES
from aurv_drake.loops.mission_metrics import MissionStats, mission_metrics
from aurv_drake.model.parameters import HYDRODYNAMIC_COEFFICIENTS, InfanteParameters

__all__ = [
    "integrate_fixed_step",
    "stability_function",
    "closed_loop_eigenvalues",
    "choose_step",
    "safety_bounds_function",
    "MetricSpec",
    "MissionMetrics",
    "block_draws",
    "metrics_from_series",
    "METRIC_NAMES",
    "unit_draws",
    "factors_from_unit",
    "BatchJob",
    "run_batch_job",
    "split_job",
    "job_step_passes",
    "job_step",
    "loop_key",
    "concatenate_jobs",
]

#: Per-draw metrics computed by :class:`MissionMetrics` (absent signals give NaN);
#: defined in :mod:`aurv_drake.loops.metrics`.
METRIC_NAMES = MISSION_METRIC_NAMES

def safety_bounds_function(loop: CompiledLoop, bounds) -> Callable[[np.ndarray], np.ndarray]:
    """``x -> valid (batch,)`` from a :class:`~aurv_drake.loops.scenarios.SafetyBounds`.

    The one health check of :mod:`aurv_drake.loops.health` (the one the Simulator
    runs of :mod:`aurv_drake.simulation` use): finite, |θ| <= max_abs_pitch_rad,
    min_depth_m <= z <= max_depth_m, |q|, |r| <= max_abs_rate_rad_s on the plant's states.
    """
    from aurv_drake.loops.health import HealthCheck

    return HealthCheck(loop.state_names, bounds).valid


# ---------------------------------------------------------------- metrics
@dataclass(frozen=True)
class MetricSpec:
    """Where the mission metrics are taken.

    Parameters
    ----------
    duration_s : float
        Mission length T [s].
    transient_s : float
        Start t_tr of the cross-track RMS and maximum [s] (0: whole mission).
    depth_windows : tuple of (t0, t1)
        Windows [s] over which ``window_depth_error_max_m`` is taken.
    """

    duration_s: float
    transient_s: float = 0.0
    depth_windows: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"MetricSpec.duration_s must be > 0, got {self.duration_s!r}")
        if not (0.0 <= self.transient_s < self.duration_s):
            raise ValueError(f"MetricSpec.transient_s must be in [0, duration_s), got {self.transient_s!r}")
        for t0, t1 in self.depth_windows:
            if not (0.0 <= t0 < t1 <= self.duration_s + 1e-9):
                raise ValueError(f"MetricSpec.depth_windows entry ({t0}, {t1}) outside [0, duration_s]")


def _signal_sources(series: Mapping[str, tuple[str, int]]) -> dict[str, tuple[str, int] | None]:
    """Locations of the signals the metrics use, from a ScenarioLoop's ``series``."""
    return {name: series.get(name) for name in
            ("depth", "desired_depth", "heading_error", "cross_track_error", "stern_angle", "rudder_angle")}


class MissionMetrics:
    """On-line accumulation of the mission metrics (module docstring) for a batch.

    An adapter: it reads the signals from the system outputs at each
    observation and feeds them to :class:`aurv_drake.loops.mission_metrics.MissionStats`,
    where the metrics are defined.

    Parameters
    ----------
    series : mapping
        ``{signal: ("system.port", index)}`` of a
        :class:`~aurv_drake.loops.diagrams.ScenarioLoop` (``depth``,
        ``desired_depth``, ``cross_track_error``, ``heading_error``,
        ``stern_angle``, ``rudder_angle``; absent ones give NaN metrics).
    spec : MetricSpec
    batch : int
    step_s : float
        Spacing of the observations, e.g. 0.5 s (the observation times are
        the ``t`` passed to :meth:`observe`).
    """

    def __init__(self, series: Mapping[str, tuple[str, int]], spec: MetricSpec, batch: int, step_s: float):
        self._sources = {name: source for name, source in _signal_sources(series).items() if source is not None}
        self._spec = spec
        self._h = float(step_s)
        self._stats = MissionStats(self._sources, spec.transient_s, spec.depth_windows, (batch,))
        self._batch = batch
        #: The output ports this observer reads (``integrate_fixed_step`` computes only these).
        self.ports = tuple(dict.fromkeys(port for port, _ in self._sources.values()))

    def observe(self, k, t, x, outputs, failed):
        signals = {}
        for name, (port, index) in self._sources.items():
            value = outputs[port][index]
            if not (isinstance(value, np.ndarray) and value.shape == (self._batch,) and value.dtype == np.float64):
                value = np.broadcast_to(np.asarray(value, dtype=float), (self._batch,))
            signals[name] = value
        self._stats.update(float(t), signals)

    def result(self) -> dict[str, np.ndarray]:
        """``{metric: (batch,) array}`` (NaN where the mission has no such signal)."""
        return self._stats.result()


def metrics_from_series(time: np.ndarray, series: Mapping[str, np.ndarray], spec: MetricSpec) -> dict:
    """The metrics of :class:`MissionMetrics` from sampled time series of one run (or a batch).

    ``series`` holds the named signals of a
    :class:`~aurv_drake.simulation.SimulationResult` (``depth``,
    ``desired_depth`` ...), time on the last axis; ``time`` should be the
    grid of the batch (e.g. a Drake run logged every 0.5 s).  Same
    definitions (:func:`aurv_drake.loops.mission_metrics.mission_metrics`) and windows.
    """
    return mission_metrics(time, series, spec.transient_s, spec.depth_windows)


# ---------------------------------------------------------------- draws
def unit_draws(count: int, seed: int, names: Sequence[str] = HYDRODYNAMIC_COEFFICIENTS, *,
               start: int = 0) -> np.ndarray:
    """Draws ``start ... start + count - 1``: ``(count, len(names))`` independent U(-1, 1) values.

    Draw ``i`` is the values ``i * len(names) ... (i + 1) * len(names) - 1``
    of the stream of ``numpy.random.default_rng(seed)`` (PCG64 seeded through
    ``SeedSequence(seed)``); ``start`` jumps there with ``PCG64.advance``
    (one double per 64-bit output), so ``unit_draws(b - a, seed, start=a)``
    equals rows ``a:b`` of ``unit_draws(b, seed)`` bit for bit, and a chunk's
    draws depend on the seed and the draw indices only, never on the chunking.
    """
    if not (isinstance(count, (int, np.integer)) and count >= 1):
        raise ValueError(f"count must be an integer >= 1, got {count!r}")
    if not (isinstance(start, (int, np.integer)) and start >= 0):
        raise ValueError(f"start must be an integer >= 0, got {start!r}")
    generator = np.random.PCG64(seed)
    if start:
        generator.advance(int(start) * len(names))
    return np.random.Generator(generator).uniform(-1.0, 1.0, size=(count, len(names)))


def factors_from_unit(unit: np.ndarray, percent: float,
                      names: Sequence[str] = HYDRODYNAMIC_COEFFICIENTS) -> dict[str, np.ndarray]:
    """Scale factors ``1 + (percent / 100) u`` per coefficient: ``{name: (count,) array}``.

    With the same ``unit`` the draws of two uncertainty levels are paired
    (the 20 % cloud is the 10 % cloud stretched), which sharpens comparisons.
    """
    if not (math.isfinite(percent) and 0 <= percent < 100):
        raise ValueError(f"percent must be in [0, 100), got {percent!r}")
    unit = np.asarray(unit, dtype=float)
    return {name: 1.0 + (percent / 100.0) * unit[:, j] for j, name in enumerate(names)}


# ---------------------------------------------------------------- jobs
@dataclass(frozen=True, eq=False)
class BatchJob:
    """One batch mission, picklable (so chunks can run in other processes).

    Parameters
    ----------
    scenario : a scenario dataclass of :mod:`aurv_drake.loops.scenarios`
        Its loop comes from :func:`aurv_drake.loops.diagrams.scenario_loop`.  Its
        outer gains K_p, θ_G, K_ψ and fins are its fields (a study's tuned
        values are applied with :func:`dataclasses.replace`); they are part
        of the compiled loop, so of :func:`loop_key`.
    controller : str
        A name or an external spec of :mod:`aurv_drake.loops.registry`; e.g. ``"gains"``: the state
        feedback of ``gains``; ``"corrected"``: the corrected laws of ``gains`` (one gain for all draws)
        and ``max_yaw_rate`` with the corrected yaw law; ``"anfsmc"``: ANFSMC of ``anfsmc`` (nominal
        model); ``"file.py:make"``: your factory.  A controller whose loop does not convert to symbolic
        runs per draw on Drake's ``Simulator`` (:func:`run_batch_job`).
    factors : mapping
        ``{coefficient: (batch,) scale factors}`` of the plant.
    spec : MetricSpec
    gains : mapping, optional
        ``{plane: (n, batch) array}`` for ``"gains"``.
    step_s, method : optional
        Of :func:`integrate_fixed_step`; None (default): chosen by
        :func:`choose_step` from the closed-loop eigenvalues of the job's
        draws at the initial state.
    sample_period_s : float
        Observation grid of the metrics [s]; the step divides it.
    current, noise : optional
        Fig. 9 only: a :class:`~aurv_drake.model.disturbances.CurrentSettings` and a
        :class:`~aurv_drake.model.disturbances.NoiseSettings` (systems of the
        Diagram, deterministic functions of time, so they compile).
    vary_gains : bool, optional
        ``"gains"`` jobs: make the controllers' K batch parameters (True), or
        constants of the compiled loop (False).  None (default): True when a
        gain has more than one column.  The engine sets True, so the compiled
        loop of a chunk does not depend on its size.
    anfsmc : AnfsmcGains, optional
        ``"anfsmc"`` jobs: the gains of both channels
        (:class:`aurv_drake.model.anfsmc.AnfsmcGains`); None (default): its defaults.
    max_yaw_rate : float or None
        ``"corrected"`` jobs: r_max of the yaw-rate reference limit [rad/s]
        (None: no limit); default
        :data:`aurv_drake.model.corrected.DEFAULT_MAX_YAW_RATE`.

    Raises
    ------
    ValueError
        If ``controller`` does not resolve (a ``ControllerSpecError``), ``anfsmc`` is not an
        ``AnfsmcGains`` or ``max_yaw_rate`` is not None or a finite number > 0.
    """

    scenario: object
    controller: str
    factors: Mapping[str, np.ndarray]
    spec: MetricSpec
    gains: Mapping[str, np.ndarray] | None = None
    step_s: float | None = None
    method: str | None = None
    sample_period_s: float = 0.5
    current: object = None
    noise: object = None
    vary_gains: bool | None = None
    anfsmc: object = None
    max_yaw_rate: float | None = DEFAULT_MAX_YAW_RATE

    def __post_init__(self):
        registry.controller(self.controller)      # a ControllerSpecError (ValueError) if it does not resolve
        if self.anfsmc is not None:
            from aurv_drake.model.anfsmc import AnfsmcGains

            if not isinstance(self.anfsmc, AnfsmcGains):
                raise ValueError(f"BatchJob.anfsmc must be an AnfsmcGains or None, got {self.anfsmc!r}")
        if self.max_yaw_rate is not None:
            rate = self.max_yaw_rate
            if isinstance(rate, bool) or not isinstance(rate, (int, float, np.floating, np.integer)) \
                    or not (math.isfinite(float(rate)) and float(rate) > 0):
                raise ValueError(f"BatchJob.max_yaw_rate must be None or a finite number > 0 [rad/s], got {rate!r}")
            object.__setattr__(self, "max_yaw_rate", float(rate))

    @property
    def batch(self) -> int:
        return len(next(iter(self.factors.values())))


def _controller_of(job: BatchJob):
    """The job's controller factory (per-draw gains (n, batch) enter as batch parameters,
    :func:`parameter_table`; the factory is built with the first column)."""
    entry = registry.controller(job.controller)
    settings = {"gains": job.gains, "anfsmc": job.anfsmc, "max_yaw_rate": job.max_yaw_rate}
    return entry.factory(**{name: settings[name] for name in entry.reads})


def _scenario_of(job: BatchJob):
    """The job's scenario as its controller flies it (the corrected laws: the ψ̇_D feed-forward)."""
    return registry.controller(job.controller).scenario(job.scenario)


def parameter_table(job: BatchJob, loop: CompiledLoop) -> np.ndarray:
    """The (m, batch) values of the loop's varied parameters for the job's draws."""
    from aurv_drake.model.plant import COEFFICIENT_NAMES, coefficient_vector

    batch = job.batch
    table = np.array(np.broadcast_to(loop.parameter_defaults[:, None], (loop.parameter_defaults.size, batch)))
    plant = next(name for name in loop.parameter_slices if name in ("vertical_plant", "horizontal_plant", "vehicle"))
    rows = loop.parameter_slices[plant]
    coefficients = coefficient_vector(InfanteParameters().scaled(dict(job.factors)))
    table[rows.start:rows.start + len(COEFFICIENT_NAMES)] = np.broadcast_to(
        coefficients.reshape(len(COEFFICIENT_NAMES), -1), (len(COEFFICIENT_NAMES), batch))
    if _per_draw_gains(job):
        for plane, K in job.gains.items():
            K = np.asarray(K, dtype=float)
            if f"{plane}_controller" in loop.parameter_slices:
                cut = loop.parameter_slices[f"{plane}_controller"]
                K = K.reshape(K.shape[0], -1)
                table[cut.start:cut.start + K.shape[0]] = np.broadcast_to(K, (K.shape[0], batch))
    return table


def _per_draw_gains(job: BatchJob) -> bool:
    if not registry.controller(job.controller).batch_gains or job.gains is None:
        return False
    if job.vary_gains is not None:
        return bool(job.vary_gains)
    return any(np.ndim(K) == 2 and np.shape(K)[1] > 1 for K in job.gains.values())


def compiled_job_loop(job: BatchJob) -> tuple[CompiledLoop, dict]:
    """The job's scenario Diagram compiled with the plant's (and, for per-draw gains, the
    controllers') numeric parameters as batch parameters; and the loop's series.

    Cached per process (the chunks of one job, and the three state-feedback
    controllers with per-draw gains, share one compiled loop): the cache key
    is everything the Diagram is built from except the draws, and except the
    gains when they are batch parameters (the loop's parameter defaults hold
    the first draw's K, which the parameter table always overrides).
    """
    return _compiled_loop_of(loop_key(job))


def loop_key(job: BatchJob) -> bytes:
    """What the job's compiled loop depends on (:func:`compiled_job_loop`'s cache key): jobs with
    equal keys (and steps) can share one batch, column by column.

    Everything the Diagram is built from is in it: the scenario (with its outer gains K_p, θ_G,
    K_ψ, fins and corrected-law flag), the controller kind, the gains unless they are batch
    parameters, the ANFSMC gains, the corrected laws' r_max, the metric spec and the disturbances.
    """
    per_draw = _per_draw_gains(job)
    gains = None
    if job.gains is not None:
        gains = {plane: np.asarray(K, dtype=float) for plane, K in sorted(job.gains.items())}
        if per_draw:   # any K will do: build with a fixed one so the key does not depend on the draws
            gains = {plane: np.zeros((K.shape[0], 1)) for plane, K in gains.items()}
    # Fields a controller does not read are set to their defaults, so they cannot split equal loops.
    reads = registry.controller(job.controller).reads
    template = replace(job, factors={}, gains=gains if "gains" in reads else None, step_s=None, method=None,
                       anfsmc=job.anfsmc if "anfsmc" in reads else None,
                       max_yaw_rate=job.max_yaw_rate if "max_yaw_rate" in reads else DEFAULT_MAX_YAW_RATE)
    return pickle.dumps((template, per_draw), protocol=4)


@lru_cache(maxsize=8)
def _compiled_loop_of(key: bytes) -> tuple[CompiledLoop, dict]:
    from aurv_drake.fast.compiled import compile_loop
    from aurv_drake.loops.diagrams import scenario_loop

    job, per_draw = pickle.loads(key)
    controller = _controller_of(job)
    disturbances = {name: value for name, value in (("current", job.current), ("noise", job.noise))
                    if value is not None}
    loop = scenario_loop(_scenario_of(job), controller, **disturbances)
    plant = next(name for name in loop.systems if name in ("vertical_plant", "horizontal_plant", "vehicle"))
    vary = (plant,) + (("vertical_controller", "horizontal_controller") if per_draw else ())
    vary = tuple(name for name in vary if name in loop.systems)
    metrics_ports = MissionMetrics(loop.series, job.spec, 1, job.sample_period_s).ports
    return compile_loop(loop, vary=vary, ports=metrics_ports), loop.series


def job_is_symbolic(job: BatchJob) -> bool:
    """True if the job's controllers convert to symbolic, so the job runs compiled; False: per draw on
    Drake's ``Simulator`` (:func:`run_batch_job`)."""
    return _symbolic_of(loop_key(job))


@lru_cache(maxsize=8)
def _symbolic_of(key: bytes) -> bool:
    from aurv_drake.loops.diagrams import controller_systems

    job, _ = pickle.loads(key)
    systems = controller_systems(_scenario_of(job), _controller_of(job))
    return all(system.ToSymbolicMaybe() is not None for system in systems.values())


def job_step_passes(job: BatchJob) -> np.ndarray:
    """The pass vector (:func:`~aurv_drake.fast.integration.stable_candidates`) of the job's draws.

    From the eigenvalues of every draw's closed-loop Jacobian at the initial
    state; the AND over the chunks of a job is the pass vector of the job.  A job that runs per
    draw (:func:`job_is_symbolic` False) has no fixed step: every candidate passes.
    """
    if not job_is_symbolic(job):
        return np.ones(len(step_candidates(job.sample_period_s)), dtype=bool)
    loop, series = compiled_job_loop(job)
    table = parameter_table(job, loop)
    x0 = np.array(np.broadcast_to(loop.initial_state[:, None], (loop.num_states, job.batch)))
    ports = MissionMetrics(series, job.spec, 1, job.sample_period_s).ports     # the integration's kernel
    eigenvalues = closed_loop_eigenvalues(loop, x0, parameters=table, ports=ports, compiled=True)
    return stable_candidates(eigenvalues, job.sample_period_s)


def job_step(job: BatchJob, passes: np.ndarray | None = None) -> tuple[str, float]:
    """``(method, step_s)`` of a job: its own if set, else the cheapest stable one for ``passes``
    (default: :func:`job_step_passes` of the job)."""
    if job.step_s is not None and job.method is not None:
        return job.method, float(job.step_s)
    method, step, _ = step_from_passes(job_step_passes(job) if passes is None else passes, job.sample_period_s)
    return job.method or method, float(job.step_s if job.step_s is not None else step)


#: The arrays of a block of draws that :func:`run_batch_job` integrates together (about eight of the
#: state's size per draw) should fit a core's L2 cache.  The Fig. 9 ANFSMC loop (67 states) on the
#: study's machine (2 MB L2), on the vector stages before the compiled metric and health passes:
#: 5.8 ms per mission in one block of 1,000 draws, 4.8 in blocks of 500, 4.4 of 250, 5.3 of 125 (best
#: of 3); the state feedback (12 states) is fastest whole (10,000 missions: 4.4 s in pieces of 1,000,
#: 8.4 s of 250).
_BLOCK_BYTES = 1 << 20
#: Fewest draws in a block: smaller blocks cost more in per-step overhead than they save.
_MIN_BLOCK_DRAWS = 100


def block_draws(num_states: int) -> int:
    """Most draws :func:`run_batch_job` integrates in one block, for a loop of ``num_states``."""
    return max(_MIN_BLOCK_DRAWS, _BLOCK_BYTES // (64 * max(1, num_states)))


def run_batch_job(job: BatchJob) -> dict[str, np.ndarray]:
    """Integrate one job.

    The scenario's Diagram is built once and compiled
    (:func:`aurv_drake.fast.compiled.compile_loop`) with the plant's coefficients
    as batch parameters; each draw is a column of the parameter table.  The
    step is chosen for the whole job; a job of more than about
    :func:`block_draws` draws is then integrated in nearly equal blocks of
    about that many (every operation on a draw is elementwise, so no number
    depends on the blocks).

    Returns
    -------
    dict
        ``{metric: (batch,)}`` for :data:`METRIC_NAMES`, plus ``failed``,
        ``failure_time`` [s], and the ``step_s`` [s] and ``stages`` (3: RK3,
        4: RK4) used, per draw.
    """
    if not job_is_symbolic(job):
        return _run_per_draw(job)
    loop, _ = compiled_job_loop(job)
    method, step = job_step(job)
    job = replace(job, method=method, step_s=step)
    blocks = max(1, round(job.batch / block_draws(loop.num_states)))
    if blocks == 1:
        return _run_block(job)
    results = [_run_block(part) for part in split_job(job, blocks)]
    return {name: np.concatenate([r[name] for r in results]) for name in results[0]}


def _run_per_draw(job: BatchJob) -> dict[str, np.ndarray]:
    """:func:`run_batch_job` of a job whose controllers do not convert to symbolic: each draw is one
    mission on Drake's ``Simulator`` (the readable path of :func:`aurv_drake.simulation.simulate`, the
    scenario's error-controlled integrator), its metrics from the sampled series
    (:func:`metrics_from_series`).  A draw that diverges is flagged ``failed`` at the time detected,
    its metrics NaN (``failure_time`` inf for a draw that completes, as in a batch).  ``step_s`` is the
    integrator's maximum step, ``stages`` 3 (RK3)."""
    from aurv_drake.loops.diagrams import scenario_loop
    from aurv_drake.simulation import SimulationDiverged, simulate

    scenario = _scenario_of(job)
    disturbances = {name: value for name, value in (("current", job.current), ("noise", job.noise))
                    if value is not None}
    rows = []
    for i in range(job.batch):
        parameters = InfanteParameters().scaled({name: float(np.asarray(v)[i]) for name, v in job.factors.items()})
        loop = scenario_loop(scenario, _controller_of(job), parameters, export_series=True, **disturbances)
        try:
            run = simulate(scenario, fast=False, loop=loop)
        except SimulationDiverged as error:
            rows.append((dict.fromkeys(METRIC_NAMES, np.nan), True, np.nan if error.time is None else error.time))
            continue
        metrics = metrics_from_series(run.time, run.series, job.spec)
        rows.append(({name: float(metrics.get(name, np.nan)) for name in METRIC_NAMES}, False, np.inf))
    output = {name: np.array([row[0][name] for row in rows], dtype=float) for name in METRIC_NAMES}
    return dict(output, failed=np.array([row[1] for row in rows], dtype=bool),
                failure_time=np.array([row[2] for row in rows], dtype=float),
                step_s=np.full(job.batch, float(scenario.integrator.max_step_s)), stages=np.full(job.batch, 3.0))


def _run_block(job: BatchJob) -> dict[str, np.ndarray]:
    """:func:`run_batch_job` of a job with its step set, in one integration."""
    loop, series = compiled_job_loop(job)
    table = parameter_table(job, loop)
    batch = job.batch
    period = job.sample_period_s
    method, step = job.method, float(job.step_s)
    every = max(1, int(round(period / step)))
    samples = int(round(job.spec.duration_s / period))
    if abs(samples * period - job.spec.duration_s) > 1e-9 or abs(every * step - period) > 1e-9:
        raise ValueError(f"the mission length {job.spec.duration_s} s must be a multiple of the sample period "
                         f"{period} s, and the step {step} s must divide the sample period")
    metrics = MissionMetrics(series, job.spec, batch, period)
    result = integrate_fixed_step(loop, job.spec.duration_s, batch, step=step, method=method,
                                  parameters=table, observers=(metrics,), observe_every=every,
                                  bounds=safety_bounds_function(loop, job.scenario.bounds), compiled=True)
    output = dict(metrics.result(), failed=result.failed, failure_time=result.failure_time,
                  step_s=np.full(batch, result.step_s), stages=np.full(batch, float(_STAGES[method])))
    # One NaN: IEEE leaves the sign of a NaN result open, and the kernel and numpy paths
    # (aurv_drake.fast.kernels) may differ in it; with this, a job's bits do not depend on the path.
    return {name: np.where(np.isnan(v), np.nan, v) if v.dtype.kind == "f" else v for name, v in output.items()}


def concatenate_jobs(jobs: Sequence[BatchJob]) -> BatchJob:
    """One job of the columns of ``jobs`` (equal :func:`loop_key` required), in order.

    Every operation on a draw is elementwise, so each draw's numbers are those of its own job.
    """
    first = jobs[0]
    if any(loop_key(job) != loop_key(first) for job in jobs[1:]):
        raise ValueError("concatenate_jobs needs jobs of one compiled loop (equal loop_key)")
    factors = {name: np.concatenate([np.asarray(job.factors[name], dtype=float) for job in jobs])
               for name in first.factors}
    gains = first.gains
    if _per_draw_gains(first):
        gains = {plane: np.concatenate([np.broadcast_to(np.asarray(job.gains[plane], dtype=float).reshape(
            np.shape(job.gains[plane])[0], -1), (np.shape(job.gains[plane])[0], job.batch)) for job in jobs], axis=1)
            for plane in first.gains}
    return replace(first, factors=factors, gains=gains)


def split_job(job: BatchJob, chunks: int) -> list[BatchJob]:
    """``job`` cut into ``chunks`` contiguous, nearly equal column ranges."""
    edges = np.linspace(0, job.batch, max(1, min(chunks, job.batch)) + 1).round().astype(int)
    parts = []
    for start, stop in zip(edges[:-1], edges[1:]):
        cut = slice(int(start), int(stop))
        gains = None if job.gains is None else {
            plane: (np.asarray(K)[:, cut] if np.ndim(K) == 2 else np.asarray(K)) for plane, K in job.gains.items()}
        parts.append(replace(job, factors={k: np.asarray(v)[cut] for k, v in job.factors.items()}, gains=gains))
    return parts

