"""The in-machine process pool of the Monte Carlo batches of :mod:`aurv_drake.fast.monte_carlo`.

:func:`run_batch_jobs` runs :class:`~aurv_drake.fast.monte_carlo.BatchJob` pieces
over a ``fork`` pool of this machine's processes (``multiprocessing.Pool``);
:func:`init_worker` makes such pools safe under signals.  The distributed
engine of the study (:mod:`study.montecarlo.engine`, on ``dask.distributed``) runs the
same pieces on any number of machines, resumably.
"""

from __future__ import annotations

import os
from dataclasses import replace
from functools import partial
from multiprocessing import get_context
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

if TYPE_CHECKING:
    from aurv_drake.fast import monte_carlo as mc

__all__ = ["run_batch_jobs", "init_worker", "follow_parent", "MIN_PIECE_DRAWS", "MAX_PIECE_DRAWS"]

#: Fewest draws in a piece of a job (smaller jobs are not cut).
MIN_PIECE_DRAWS = 100
#: Most draws in a piece: a larger job is cut into more pieces than ``chunks``.  The arrays of a piece
#: of ~1,000 draws stay in the cache (ANFSMC, 4,000 draws on 2 processes: 21.2 s in pieces of 2,000,
#: 17.1 s of 1,000, 18.3 s of 500).
MAX_PIECE_DRAWS = 1000


def _pieces(batch: int, chunks: int, min_piece: int) -> int:
    """Pieces of a job of ``batch`` draws: ``chunks``, more if a piece would exceed
    :data:`MAX_PIECE_DRAWS`, fewer if it would have fewer than ``min_piece`` draws."""
    wanted = max(chunks, -(-batch // MAX_PIECE_DRAWS))
    return max(1, min(wanted, batch // max(1, min_piece)))


def _concatenate(results: Sequence[dict]) -> dict[str, np.ndarray]:
    return {key: np.concatenate([r[key] for r in results]) for key in results[0]}


def run_batch_jobs(jobs: Sequence["mc.BatchJob"], *, chunks: int = 2, processes: int | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   min_piece: int = MIN_PIECE_DRAWS) -> list[dict]:
    """Run several jobs, each cut into ``chunks`` pieces, over a pool of ``processes``.

    The in-machine pool (``fork``); :mod:`study.montecarlo.engine` runs the same
    pieces on Dask.  A job without a step gets one for all its pieces: the
    pieces' pass vectors (:func:`job_step_passes`) are computed first and
    combined, so the numbers depend neither on ``chunks`` nor on ``processes``.

    Parameters
    ----------
    jobs : sequence of BatchJob
    chunks : int
        Pieces per job: more if a piece would have over :data:`MAX_PIECE_DRAWS` draws, fewer if
        it would have under ``min_piece``.
    processes : int, optional
        Worker processes (``fork``); default ``min(2, os.cpu_count())``;
        1 runs in this process.  The pool's workers are stopped (SIGTERM) once the last
        piece is in, or at once on an exception here (a failed piece, a signal handler's),
        without waiting for the pieces they run.  A worker killed from outside is
        replaced by ``multiprocessing.Pool``, but its piece is lost: the call then waits
        until interrupted (a ``concurrent.futures`` pool would raise, but its public API
        cannot stop running workers).
    progress : callable, optional
        ``progress(draws_done, draws_total)``, called as each piece finishes.
    min_piece : int
        Fewest draws in a piece (default :data:`MIN_PIECE_DRAWS`): a smaller job
        is not cut, and a single piece runs in this process.

    Returns
    -------
    list of dict
        One ``{metric: (batch,)}`` per job, in job order.
    """
    from aurv_drake.fast import monte_carlo as mc

    # A small job stays whole: below min_piece draws a piece costs more in per-step overhead
    # (and a pool in start-up) than it saves; the numbers do not depend on the cut.
    pieces = [(index, part) for index, job in enumerate(jobs)
              for part in mc.split_job(job, _pieces(job.batch, chunks, min_piece))]
    # Largest pieces first keeps the two workers busy to the end.
    order = sorted(range(len(pieces)), key=lambda i: -_cost(pieces[i][1]))
    processes = processes if processes is not None else min(2, os.cpu_count() or 1)
    total, done = sum(part.batch for _, part in pieces), 0
    pool = None
    if processes > 1 and len(pieces) > 1:
        pool = get_context("fork").Pool(processes, initializer=init_worker, initargs=(os.getpid(),))
    try:
        unset = [i for i in order if pieces[i][1].step_s is None or pieces[i][1].method is None]
        passes: dict[int, np.ndarray] = {}
        for i, value in _map(pool, mc.job_step_passes, [(i, pieces[i][1]) for i in unset]):
            index = pieces[i][0]
            passes[index] = value if index not in passes else passes[index] & value
        steps = {index: mc.job_step(jobs[index], value) for index, value in passes.items()}
        work = [(i, replace(part, method=steps[index][0], step_s=steps[index][1]) if index in steps else part)
                for i, (index, part) in ((i, pieces[i]) for i in order)]
        outputs: list = [None] * len(pieces)
        for i, output in _map(pool, mc.run_batch_job, work):
            outputs[i] = output
            done += pieces[i][1].batch
            if progress is not None:
                progress(done, total)
    finally:
        # Every piece is in, or an interruption (a signal) or a failed piece: ``terminate`` stops
        # the workers now, whatever they run, and joins them.
        if pool is not None:
            pool.terminate()
            pool.join()
    grouped: list[list] = [[] for _ in jobs]
    for (index, _), output in zip(pieces, outputs):
        grouped[index].append(output)
    return [_concatenate(parts) for parts in grouped]


def _map(pool, function, items):
    """``(key, function(item))`` for ``(key, item)`` in ``items``, in this process or on ``pool``
    (in completion order)."""
    if pool is None:
        return (_keyed(function, pair) for pair in items)
    return pool.imap_unordered(partial(_keyed, function), items)


def _keyed(function, pair):
    key, item = pair
    return key, function(item)


def init_worker(parent_pid: int) -> None:
    """Initializer of every worker pool: the parent alone handles SIGINT/SIGTERM.

    A worker ignores SIGINT (Ctrl-C reaches the whole process group; the parent stops the
    pool), takes the default action on SIGTERM (the parent's handler is not inherited), and
    is killed when its parent dies (:func:`follow_parent`), so no worker outlives the
    command even if the parent is killed with SIGKILL.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    follow_parent(parent_pid, signal.SIGKILL)


def follow_parent(parent_pid: int, death_signal: int) -> None:
    """In a forked child of ``parent_pid``: get ``death_signal`` when the parent dies (Linux
    ``PR_SET_PDEATHSIG``), and exit now if it already has."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, death_signal, 0, 0, 0)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:      # the parent died before prctl took effect
        os._exit(1)


def _cost(job: "mc.BatchJob") -> float:
    """Rough relative cost (for scheduling only)."""
    from aurv_drake.loops import registry

    per_draw = registry.controller(job.controller).cost_per_draw
    return job.spec.duration_s * (50.0 + per_draw * job.batch)
