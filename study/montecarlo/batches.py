"""Monte Carlo batches on this machine's cores, without a cluster: :func:`run_batch_jobs`.

It runs :class:`~aurv_drake.fast.monte_carlo.BatchJob` pieces on forked processes
(:func:`study.background.map_forked`, the study's one in-machine mechanism); the engine of the study
(:mod:`study.montecarlo.engine`, on ``dask.distributed``) runs the same pieces on any number of machines,
resumably.  The benchmark (:mod:`study.bench.monte_carlo`) times it.
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Callable, Sequence

import numpy as np

from aurv_drake.fast import monte_carlo as mc
from aurv_drake.loops import registry
from study.background import map_forked

__all__ = ["run_batch_jobs", "MIN_PIECE_DRAWS", "MAX_PIECE_DRAWS"]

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


def _cost(job: mc.BatchJob) -> float:
    """Rough relative cost (for ordering only)."""
    return job.spec.duration_s * (50.0 + registry.controller(job.controller).cost_per_draw * job.batch)


def run_batch_jobs(jobs: Sequence[mc.BatchJob], *, chunks: int = 2, processes: int | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   min_piece: int = MIN_PIECE_DRAWS) -> list[dict]:
    """Run several jobs, each cut into ``chunks`` pieces, on ``processes`` forked processes.

    A job without a step gets one for all its pieces: the pieces' pass vectors
    (:func:`aurv_drake.fast.monte_carlo.job_step_passes`) are computed first and combined, so the
    numbers depend neither on ``chunks`` nor on ``processes``.

    Parameters
    ----------
    jobs : sequence of BatchJob
    chunks : int
        Pieces per job: more if a piece would have over :data:`MAX_PIECE_DRAWS` draws, fewer if
        it would have under ``min_piece``.
    processes : int, optional
        Worker processes (``fork``); default ``min(2, os.cpu_count())``; 1 runs in this process.
        On an exception here (a failed piece, a signal handler's, one raised by ``progress``) the
        workers are killed at once, without waiting for the pieces they run
        (:func:`study.background.map_forked`).
    progress : callable, optional
        ``progress(draws_done, draws_total)``, called as each piece finishes.
    min_piece : int
        Fewest draws in a piece (default :data:`MIN_PIECE_DRAWS`): a smaller job is not cut.

    Returns
    -------
    list of dict
        One ``{metric: (batch,)}`` per job, in job order.
    """
    # A small job stays whole: below min_piece draws a piece costs more in per-step overhead than it
    # saves; the numbers do not depend on the cut.
    pieces = [(index, part) for index, job in enumerate(jobs)
              for part in mc.split_job(job, _pieces(job.batch, chunks, min_piece))]
    # Dearest first, dealt alternately to the workers (map_forked), keeps them busy to the end.
    order = sorted(range(len(pieces)), key=lambda i: -_cost(pieces[i][1]))
    processes = processes if processes is not None else min(2, os.cpu_count() or 1)
    unset = [i for i in order if pieces[i][1].step_s is None or pieces[i][1].method is None]
    passes: dict[int, np.ndarray] = {}
    for i, value in zip(unset, map_forked(lambda i: mc.job_step_passes(pieces[i][1]), unset, processes)):
        index = pieces[i][0]
        passes[index] = value if index not in passes else passes[index] & value
    steps = {index: mc.job_step(jobs[index], value) for index, value in passes.items()}
    work = [replace(part, method=steps[index][0], step_s=steps[index][1]) if index in steps else part
            for index, part in (pieces[i] for i in order)]
    total, done = sum(part.batch for _, part in pieces), 0
    outputs: list = [None] * len(pieces)

    def finished(k: int, output: dict) -> None:
        nonlocal done
        outputs[order[k]] = output
        done += work[k].batch
        if progress is not None:
            progress(done, total)

    map_forked(lambda part: mc.run_batch_job(part), work, processes if len(work) > 1 else 1, on_result=finished)
    grouped: list[list] = [[] for _ in jobs]
    for (index, _), output in zip(pieces, outputs):
        grouped[index].append(output)
    return [{key: np.concatenate([r[key] for r in parts]) for key in parts[0]} for parts in grouped]
