"""The Monte Carlo engine on ``dask.distributed``: chunked, resumable, the same numbers anywhere.

A run is a list of jobs (:class:`DrawnJob`: a controller on a mission over
seeded draws of every hydrodynamic coefficient; :class:`ExplicitJob`: a
:class:`~aurv_drake.fast.monte_carlo.BatchJob` with its own columns).  Each job is
cut into chunks of ``chunk_size`` draws, one task per chunk.

Same numbers for any chunk size, worker count or scheduler:

* a chunk's draws are generated on the worker from the seed and the draw
  indices alone (:func:`aurv_drake.fast.monte_carlo.unit_draws` with ``start``: draw
  ``i`` is a fixed stretch of the seed's PCG64 stream, reached with
  ``PCG64.advance``).  This is a counter-based stream; spawning one
  ``SeedSequence`` child per chunk would tie the draws to the chunking;
* a job's fixed step is chosen once (first pass: every chunk's pass vector,
  :func:`aurv_drake.fast.monte_carlo.job_step_passes`; their AND is the job's, or
  that of its ``step_group``), recorded in ``steps.json`` and given to every
  chunk;
* everything applied to a draw is elementwise over the batch (numpy's
  ufuncs give a value the same bits wherever it sits in an array; tested
  in ``tests/test_monte_carlo_engine.py``).  Across machines of different CPU
  families (SIMD code paths of numpy's transcendental functions) the last
  bits may differ; one cluster of identical workers, or one machine, is
  bit-identical.

Where it runs (:func:`executor`):

* small runs (fewer than ``min_cluster_draws`` draws left, or ``workers=1``)
  run in this process, with no cluster;
* otherwise an in-process ``LocalCluster`` sized to the machine (one
  single-threaded worker process per core), started for the run and closed
  at its end, also on an exception, Ctrl-C or SIGTERM (the CLI turns SIGTERM
  into an exception);
* ``scheduler="tcp://host:8786"`` uses an existing cluster
  (``dask scheduler`` / ``dask worker``; README "Running on a cluster").

Resumable (:class:`study.montecarlo.store.ChunkStore`): with a store, each finished
chunk is written at once (Parquet, atomically) by the client as its task's
result arrives, with its record of the run (:func:`chunk_identity`, the
step); a re-run skips the chunks on disk whose record is this run's and
recomputes the others (one line says how many and why).  A worker that dies costs
its running task (one chunk, or the chunks ``pack`` put in one batch), which
the scheduler reruns elsewhere; results are keyed by chunk, so none is lost
or counted twice.  The client writes the files, so workers on other machines
need no shared file system.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
import uuid
from dataclasses import dataclass, replace
from typing import Callable, Iterator, Mapping, Sequence

import numpy as np

from aurv_drake.model.corrected import DEFAULT_MAX_YAW_RATE
from aurv_drake.fast.monte_carlo import (BatchJob, MetricSpec, concatenate_jobs, factors_from_unit, job_is_symbolic,
                                         job_step, job_step_passes, loop_key, run_batch_job, unit_draws)
from aurv_drake.loops import registry
from aurv_drake.model.parameters import HYDRODYNAMIC_COEFFICIENTS

__all__ = ["DrawnJob", "ExplicitJob", "run_jobs", "executor", "plan_chunks", "chunk_identity", "MIN_CLUSTER_DRAWS",
           "SCHEDULER_TIMEOUT_S", "SchedulerUnreachable"]

#: Below this many draws left to run, the engine runs in this process (a local cluster costs seconds to start).
MIN_CLUSTER_DRAWS = 4000
#: How long to wait for ``scheduler=`` to answer before giving up [s].
SCHEDULER_TIMEOUT_S = 5


class SchedulerUnreachable(RuntimeError):
    """The Dask scheduler given did not answer (one line, naming its address)."""


@dataclass(frozen=True, eq=False)
class DrawnJob:
    """One controller on one mission over ``count`` seeded draws of every coefficient in ±``percent`` %.

    Parameters
    ----------
    key : str
        Name of the job in the output directory (letters, digits, ``_.=+-``, ``/``).
    scenario : a scenario dataclass of :mod:`aurv_drake.loops.scenarios`
    controller : str
        As :class:`~aurv_drake.fast.monte_carlo.BatchJob` (a name or spec of
        :mod:`aurv_drake.loops.registry`); ``"gains"`` jobs make K a batch parameter (one compiled
        loop for every state feedback); a controller that does not convert to symbolic runs per draw,
        in chunks of at most :data:`PER_DRAW_CHUNK`.
    spec : MetricSpec
    percent : float
        Uncertainty level: factor ``1 + (percent / 100) u``, u ~ U(-1, 1).
    count : int
        Draws 0 ... count - 1.
    seed : int
    gains : mapping, optional
        ``{plane: (n,) K}`` for ``"gains"`` and ``"corrected"``.
    current, noise : optional
        Disturbance systems of the Fig. 9 loop (:class:`~aurv_drake.fast.monte_carlo.BatchJob`).
    tilt : sequence of float, optional
        Importance sampling (:mod:`study.montecarlo.sampling`): per coefficient, the
        exponential tilt λ_j of the proposal; the chunk then carries a
        ``weight`` column (likelihood ratio).  None: plain sampling.
    step_group : str, optional
        Jobs of one step group share one fixed step: the cheapest stable for
        all their draws (the AND of all their chunks' pass vectors); default:
        the job alone.
    anfsmc : AnfsmcGains, optional
        ``"anfsmc"`` jobs: both channels' gains (default: the library's).
    max_yaw_rate : float or None
        ``"corrected"`` jobs: r_max [rad/s] (default: the library's; None: no limit).

    The scenario carries the outer gains and fins flown (e.g.
    :func:`study.paper.paper_runs.scenario_for`); everything that builds the
    compiled loop, the outer gains included, is in the loop key of the
    chunks (:func:`aurv_drake.fast.monte_carlo.loop_key`).
    """

    key: str
    scenario: object
    controller: str
    spec: MetricSpec
    percent: float
    count: int
    seed: int
    gains: Mapping[str, np.ndarray] | None = None
    current: object = None
    noise: object = None
    tilt: tuple[float, ...] | None = None
    step_group: str | None = None
    anfsmc: object = None
    max_yaw_rate: float | None = DEFAULT_MAX_YAW_RATE

    def __post_init__(self):
        if not (isinstance(self.count, (int, np.integer)) and self.count >= 1):
            raise ValueError(f"DrawnJob.count must be an integer >= 1, got {self.count!r}")
        if not (0 <= self.percent < 100):
            raise ValueError(f"DrawnJob.percent must be in [0, 100), got {self.percent!r}")

    def unit(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Draws ``start ... stop - 1`` in [-1, 1] and their likelihood ratios (None: plain sampling)."""
        unit = unit_draws(stop - start, self.seed, start=start)
        if self.tilt is None:
            return unit, None
        from study.montecarlo.sampling import tilted_from_unit

        return tilted_from_unit(unit, self.tilt)

    def piece(self, start: int, stop: int) -> BatchJob:
        unit, _ = self.unit(start, stop)
        factors = factors_from_unit(unit, self.percent)
        gains = None
        if self.gains is not None:
            gains = {plane: np.asarray(K, dtype=float).reshape(-1) for plane, K in self.gains.items()}
        return BatchJob(self.scenario, self.controller, factors, self.spec, gains=gains, current=self.current,
                        noise=self.noise, vary_gains=True if registry.controller(self.controller).batch_gains else None,
                        anfsmc=self.anfsmc, max_yaw_rate=self.max_yaw_rate)

    def extra_columns(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Columns stored with the metrics: the unit draws (``u_<coefficient>``) and the ``weight``."""
        unit, weight = self.unit(start, stop)
        columns = {f"u_{name}": unit[:, j] for j, name in enumerate(HYDRODYNAMIC_COEFFICIENTS)}
        if weight is not None:
            columns["weight"] = weight
        return columns


@dataclass(frozen=True, eq=False)
class ExplicitJob:
    """A :class:`~aurv_drake.fast.monte_carlo.BatchJob` whose columns are given (e.g. the vertex runs of the sweep)."""

    key: str
    job: BatchJob
    step_group: str | None = None

    @property
    def count(self) -> int:
        return self.job.batch

    @property
    def controller(self) -> str:
        return self.job.controller

    def piece(self, start: int, stop: int) -> BatchJob:
        cut = slice(start, stop)
        gains = None if self.job.gains is None else {
            plane: (np.asarray(K)[:, cut] if np.ndim(K) == 2 else np.asarray(K)) for plane, K in self.job.gains.items()}
        vary = self.job.vary_gains
        if vary is None and registry.controller(self.job.controller).batch_gains and self.job.gains:
            vary = any(np.ndim(K) == 2 and np.shape(K)[1] > 1 for K in self.job.gains.values())
        return replace(self.job, factors={k: np.asarray(v)[cut] for k, v in self.job.factors.items()}, gains=gains,
                       vary_gains=vary)

    def extra_columns(self, start: int, stop: int) -> dict[str, np.ndarray]:
        return {}


def plan_chunks(jobs: Sequence, chunk_size: int) -> list[tuple[int, int, int]]:
    """``(job index, start, stop)`` of every chunk, in job order."""
    if not (isinstance(chunk_size, (int, np.integer)) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    keys = [job.key for job in jobs]
    if len(set(keys)) != len(keys):
        raise ValueError(f"job keys must be distinct, got {keys}")
    sizes = [chunk_size if job_is_symbolic(job.piece(0, 1)) else min(chunk_size, PER_DRAW_CHUNK) for job in jobs]
    return [(i, start, min(start + size, job.count))
            for i, (job, size) in enumerate(zip(jobs, sizes)) for start in range(0, job.count, size)]


def _digest(*parts) -> str:
    hasher = hashlib.sha256()
    for part in parts:
        hasher.update(part if isinstance(part, bytes) else repr(part).encode())
    return hasher.hexdigest()


def _arrays_digest(arrays) -> str | None:
    """A hash of ``{name: array}`` (names, dtypes, shapes and bytes), None for None."""
    if arrays is None:
        return None
    parts = []
    for name in sorted(arrays):
        values = np.ascontiguousarray(arrays[name])
        parts += [name, str(values.dtype), values.shape, values.tobytes()]
    return _digest(*parts)


def chunk_identity(job, start: int, stop: int) -> dict:
    """What draws ``start ... stop - 1`` of ``job`` depend on, JSON-ready: the chunk's record of its job
    (:meth:`study.montecarlo.store.ChunkStore.record`; the step is added by :func:`run_jobs`).

    ``loop``: a hash of :func:`aurv_drake.fast.monte_carlo.loop_key` (everything the compiled loop is built
    from: scenario with outer gains and fins, controller, disturbances, metric spec); ``inputs``: a hash
    of the chunk's batch columns (the drawn factors, per-draw gains) and of the gains, so a chunk made
    from other draws or gains never matches.
    """
    piece = job.piece(start, stop)
    gains = None if piece.gains is None else {plane: np.asarray(K, dtype=float) for plane, K in piece.gains.items()}
    tilt = getattr(job, "tilt", None)
    return {"job": {
        "type": type(job).__name__, "key": job.key, "count": int(job.count), "controller": job.controller,
        "seed": getattr(job, "seed", None), "percent": getattr(job, "percent", None),
        "tilt": None if tilt is None else [float(v) for v in tilt], "step_group": job.step_group,
        "loop": _digest(loop_key(piece)),
        "inputs": _digest(_arrays_digest({k: np.asarray(v) for k, v in piece.factors.items()}),
                          _arrays_digest(gains)),
    }}


# ---------------------------------------------------------------- tasks (run on the workers)
@functools.lru_cache(maxsize=1)
def _tune_allocator() -> bool:
    """In a Dask worker process, undo the allocator setting ``distributed`` gives it.

    A nanny spawns its worker with ``MALLOC_TRIM_THRESHOLD_=65536``, which
    switches off glibc's dynamic mmap threshold: every numpy temporary above
    128 kB (a (states, batch) array of a few thousand draws) is then mapped
    and unmapped on each use.  Measured on a 3,000-draw batch of the circle
    mission: 5.2 s in a worker against 3.9 s in a plain process, 4.3 s after
    this call (M_MMAP_THRESHOLD 256 MB, M_TRIM_THRESHOLD 512 MB, so the
    heap keeps the temporaries between steps).  Elsewhere (this process, a
    non-glibc system) nothing is changed.  Returns whether it was applied.
    """
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(-3, 256 << 20)) and bool(libc.mallopt(-1, 512 << 20))  # M_MMAP_, M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        return False


def chunk_passes(job, start: int, stop: int) -> np.ndarray:
    """Task: the pass vector of one chunk's draws (which fixed steps are stable for all of them)."""
    _tune_allocator()
    return job_step_passes(job.piece(start, stop))


def chunk_result(parts: Sequence[tuple], method: str, step: float) -> list[dict[str, np.ndarray]]:
    """Task: the per-draw columns of chunks ``[(job, start, stop), ...]`` of one compiled loop and step,
    integrated as one batch (:func:`aurv_drake.fast.monte_carlo.concatenate_jobs`), one dict per chunk."""
    _tune_allocator()
    whole = replace(concatenate_jobs([job.piece(start, stop) for job, start, stop in parts]), method=method,
                    step_s=step)
    output = run_batch_job(whole)
    results, offset = [], 0
    for job, start, stop in parts:
        cut = slice(offset, offset + stop - start)
        results.append(dict({name: values[cut] for name, values in output.items()}, **job.extra_columns(start, stop)))
        offset += stop - start
    return results


#: Draws per chunk of a job that runs per draw on Drake's Simulator (its controller does not convert to
#: symbolic, :func:`aurv_drake.fast.monte_carlo.job_is_symbolic`): ~2.7 s per 600 s mission, so a chunk of
#: 10 is ~30 s of one worker, and progress and resuming stay fine-grained.
PER_DRAW_CHUNK = 10


def pack_tasks(jobs: Sequence, chunks: Sequence[tuple[int, int, int]], steps: Mapping[str, tuple],
               pack: int | None) -> list[list[tuple[int, int, int]]]:
    """Chunks grouped into tasks: chunks of one compiled loop and step share a task up to ``pack`` draws
    (None: one chunk per task; at most the registry's ``max_task_draws`` for an expensive controller); the
    most expensive tasks first (the registry's ``task_cost_ms``), so that the longest ones do not start last."""
    groups: dict[tuple, list] = {}
    for chunk in chunks:
        job = jobs[chunk[0]]
        key = (loop_key(job.piece(0, 1)), tuple(steps[job.key]))
        groups.setdefault(key, []).append(chunk)
    tasks = []
    for members in groups.values():
        task, draws = [], 0
        cap = registry.controller(jobs[members[0][0]].controller).max_task_draws
        limit = None if pack is None else min(pack, cap or pack)
        for chunk in members:
            size = chunk[2] - chunk[1]
            if task and (limit is None or draws + size > limit):
                tasks.append(task)
                task, draws = [], 0
            task.append(chunk)
            draws += size
        tasks.append(task)

    def cost(task):
        fixed, per_draw = registry.controller(jobs[task[0][0]].controller).task_cost_ms
        return fixed + per_draw * sum(stop - start for _, start, stop in task)

    return sorted(tasks, key=lambda task: -cost(task))


# ---------------------------------------------------------------- where tasks run
class _Inline:
    """Runs tasks in this process, in order (small runs)."""

    def map(self, function, calls: Sequence[tuple]) -> Iterator[tuple[int, object]]:
        for index, call in enumerate(calls):
            yield index, function(*call)


class _Dask:
    """Runs tasks on a ``distributed.Client``, yielding results as they complete."""

    def __init__(self, client):
        self.client = client

    def map(self, function, calls: Sequence[tuple]) -> Iterator[tuple[int, object]]:
        from distributed import as_completed

        futures = {}
        run = uuid.uuid4().hex[:12]
        for index, call in enumerate(calls):
            future = self.client.submit(function, *call, pure=False, key=f"{function.__name__}-{run}-{index}")
            futures[future] = index
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            for future in futures:
                future.release()


@contextlib.contextmanager
def executor(*, scheduler: str | None = None, workers: int | None = None, draws: int = 0,
             min_cluster_draws: int = MIN_CLUSTER_DRAWS, cluster: bool | None = None):
    """Where the tasks of a run go (module docstring): this process, a LocalCluster, or ``scheduler``.

    ``cluster``: None (default) decides from ``draws`` and ``workers``; True
    always starts a local cluster (of ``workers``, even 1); False never.
    The LocalCluster and the client are closed when the block exits, however it exits.
    """
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    if cluster is None:
        cluster = draws >= min_cluster_draws and workers != 1
    if scheduler is None and not cluster:
        yield _Inline()
        return
    from distributed import Client, LocalCluster

    local = None
    client = None
    try:
        if scheduler is None:
            import dask

            single = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
            # Workers forked from this process, which has imported and loaded what they run: 0.3 s
            # to start two, against 1.3-1.5 s spawned (measured on the study's Monte Carlo).
            with dask.config.set({"distributed.worker.multiprocessing-method": "fork"}):
                local = LocalCluster(n_workers=workers or (os.cpu_count() or 1), threads_per_worker=1, processes=True,
                                     dashboard_address=None, worker_dashboard_address=None,
                                     # its HTTP server (health routes) on a free port, not 8787 (taken: a warning)
                                     scheduler_kwargs={"dashboard_address": ":0"},
                                     silence_logs=logging.CRITICAL, env=single, preload=["study.montecarlo.worker"])
            client = Client(local)
        else:
            try:
                client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
            except (OSError, TimeoutError) as error:       # not reachable within the timeout
                raise SchedulerUnreachable(f"--scheduler {scheduler}: no answer within {SCHEDULER_TIMEOUT_S} s "
                                           f"({str(error).splitlines()[0] if str(error) else type(error).__name__})"
                                           ) from None
            except Exception as error:      # something answered, not a Dask scheduler (its handshake fails)
                text = str(error).splitlines()[0][:120] if str(error) else ""
                raise SchedulerUnreachable(f"--scheduler {scheduler}: not a Dask scheduler "
                                           f"({type(error).__name__}{': ' + text if text else ''})") from None
        yield _Dask(client)
    finally:
        if client is not None:
            with contextlib.suppress(Exception):
                client.close(timeout=10)
        if local is not None:
            with contextlib.suppress(Exception):
                local.close(timeout=10)


# ---------------------------------------------------------------- the run
def run_jobs(jobs: Sequence, *, chunk_size: int = 1000, pack: int | None = None, store=None,
             scheduler: str | None = None,
             workers: int | None = None, min_cluster_draws: int = MIN_CLUSTER_DRAWS, cluster: bool | None = None,
             progress: Callable[[int, int], None] | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Run ``jobs`` chunk by chunk and return every job's per-draw columns.

    Parameters
    ----------
    jobs : sequence of DrawnJob or ExplicitJob
    chunk_size : int
        Draws per chunk (the unit of the output files and of resuming); the
        numbers do not depend on it.
    pack : int, optional
        Chunks of one compiled loop and step (e.g. several state feedbacks,
        or several levels) share a task, one numpy batch, up to ``pack``
        draws (:func:`pack_tasks`): fewer, larger batches amortize the
        per-step cost of numpy.  None: one chunk per task.  The numbers do
        not depend on it either.
    store : study.montecarlo.store.ChunkStore, optional
        Where finished chunks are written (and found again on a re-run).
    scheduler : str, optional
        Address of an existing Dask scheduler; default: see :func:`executor`.
    workers : int, optional
        Workers of the local cluster (default: one per core); 1 runs in this process.
    min_cluster_draws : int
        Runs with fewer draws left than this stay in this process.
    cluster : bool, optional
        Force (True) or forbid (False) the local cluster (:func:`executor`).
    progress : callable, optional
        ``progress(draws_done, draws_total)`` after every finished chunk (and
        once at the start, counting the chunks found on disk).

    Returns
    -------
    dict
        ``{job.key: {column: (job.count,) array}}``, draws in order.
    """
    chunks = plan_chunks(jobs, chunk_size)
    results: dict[tuple[int, int, int], dict] = {}
    identities: dict[tuple[int, int, int], dict] = {}
    stored_steps: dict[tuple[int, int, int], object] = {}      # the step each chunk found on disk records
    bad: list[str] = []                                         # chunks on disk that are recomputed, and why
    steps = dict(store.steps()) if store is not None else {}
    if store is not None:
        for chunk in chunks:
            i, start, stop = chunk
            identities[chunk] = chunk_identity(jobs[i], start, stop)
            found, record, problem = store.load(jobs[i].key, start, stop, identities[chunk])
            if problem is None and found is not None:
                step = record.get("step")
                if jobs[i].key in steps and step != list(steps[jobs[i].key]):
                    problem = (f"{store.path(jobs[i].key, start, stop).relative_to(store.root)} was integrated with "
                               f"step {step}, this run with {list(steps[jobs[i].key])}")
                else:
                    results[chunk], stored_steps[chunk] = found, step
            if problem is not None:
                bad.append(problem)
    todo = [chunk for chunk in chunks if chunk not in results]
    total = sum(stop - start for _, start, stop in chunks)
    done = total - sum(stop - start for _, start, stop in todo)
    group = [job.step_group or job.key for job in jobs]
    # Step groups without a recorded step (a new run, or steps.json lost: the found chunks' steps are
    # then checked against the one chosen again).
    missing = {group[i] for i, _, _ in chunks if jobs[i].key not in steps}
    if bad:
        store.notify(f"{store.text}: recomputing {len(bad)} chunk file(s) not usable for this run (first: {bad[0]})")
        bad.clear()
    if progress is not None:
        progress(done, total)
    if todo or missing:
        with executor(scheduler=scheduler, workers=workers, draws=total - done,
                      min_cluster_draws=min_cluster_draws, cluster=cluster) as pool:
            needed = {i for i in range(len(jobs)) if group[i] in missing}   # every job of those step groups
            if needed:
                calls = [(jobs[i], start, stop) for i, start, stop in chunks if i in needed]
                owners = [group[i] for i, _, _ in chunks if i in needed]
                passes: dict[str, np.ndarray] = {}
                for index, value in pool.map(chunk_passes, calls):
                    owner = owners[index]
                    passes[owner] = value if owner not in passes else passes[owner] & value
                new = {jobs[i].key: job_step(jobs[i].piece(0, 1), passes[group[i]]) for i in sorted(needed)}
                steps.update(new)
                if store is not None:
                    store.set_steps(new)
                for chunk in [chunk for chunk in results if chunk[0] in needed]:
                    if stored_steps.get(chunk) != list(steps[jobs[chunk[0]].key]):
                        i, start, stop = chunk
                        bad.append(f"{store.path(jobs[i].key, start, stop).relative_to(store.root)} was integrated "
                                   f"with step {stored_steps.get(chunk)}, this run with {list(steps[jobs[i].key])}")
                        del results[chunk]
                        todo.append(chunk)
                        done -= stop - start
            if bad:
                store.notify(f"{store.text}: recomputing {len(bad)} chunk file(s) not usable for this run "
                             f"(first: {bad[0]})")
            todo.sort()
            tasks = pack_tasks(jobs, todo, steps, pack)
            calls = [([(jobs[i], start, stop) for i, start, stop in task],) + tuple(steps[jobs[task[0][0]].key])
                     for task in tasks]
            for index, values in pool.map(chunk_result, calls):
                for chunk, value in zip(tasks[index], values):
                    if store is not None:
                        meta = dict(identities[chunk], step=list(steps[jobs[chunk[0]].key]))
                        store.write(jobs[chunk[0]].key, chunk[1], chunk[2], value, meta)
                    results[chunk] = value
                    done += chunk[2] - chunk[1]
                if progress is not None:
                    progress(done, total)
    output = {}
    for i, job in enumerate(jobs):
        parts = [results[chunk] for chunk in chunks if chunk[0] == i]
        output[job.key] = {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}
    return output
