"""Our integrator for single missions: Kutta's third-order Runge-Kutta under error control.

The fast path of :func:`aurv_drake.simulation.simulate` integrates the loop
compiled from its Diagram (:func:`aurv_drake.fast.compiled.compile_loop`) with
:func:`integrate_mission`, one call into machine code per mission.  The method
is the one a scenario's :class:`~aurv_drake.loops.scenarios.IntegratorSettings`
name (``runge_kutta3``, the default): Kutta's RK3 (stages at t, t + h/2,
t + h; weights 1/6, 4/6, 1/6), with the midpoint rule x + h k₂ as the embedded
second-order solution.  Textbook step-size control (Hairer, Nørsett & Wanner,
*Solving ODEs I*, §II.4):

* error: the largest absolute difference of the two solutions over the
  states; the step is accepted if it is at most ``target_accuracy``;
* next step: ``0.9 h (accuracy / error)^(1/3)``, kept within [0.1 h, 5 h] and
  at most ``max_step_s``; the first step is 0.1 ``max_step_s``;
* steps end exactly on every sample time (k · ``sample_period_s``) and chunk
  end; a step that would stop within 1 % short of such a time is stretched
  to it, and a step shortened to reach one leaves the step size it was
  shortened from for the next.

This is Drake's ``runge_kutta3`` scheme (same stages, same error estimate,
same accuracy meaning) but not a copy of Drake's stepping: the samples agree
with Drake's ``Simulator`` to the integration error, not bit for bit
(``tests/test_missions.py`` compares every scenario and controller by
tolerance).  A Drake upgrade cannot change a fast-path number.

A run stops, and says why in ``info``, at the first

* non-finite stage or state (:data:`NON_FINITE`),
* step below ``1e-14 · max(1, |t|)`` (:data:`STEP_TOO_SMALL`),
* chunk taking more than ``max_steps_per_chunk`` steps (:data:`STALLED`):
  the step budget of :mod:`aurv_drake.simulation`, which also bounds the
  work of a mission (at most that many steps per chunk).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

from functools import lru_cache
from pathlib import Path

import numpy as np
from numba import types

from aurv_drake.fast.compiled import CompiledLoop, scalar_kernel
from aurv_drake.fast.kernels import compiled_functions

__all__ = ["MissionRun", "integrate_mission", "compiled_integrator", "loop_kernel", "run_mission", "COMPLETED", "NON_FINITE", "STEP_TOO_SMALL",
           "STALLED"]

#: Status of a mission (``MissionRun.status``).
COMPLETED, NON_FINITE, STEP_TOO_SMALL, STALLED = 0, 1, 2, 3
#: How a status reads in an error message.
STATUS_TEXT = {NON_FINITE: "a non-finite state or derivative", STEP_TOO_SMALL: "the step size fell below 1e-14 s",
               STALLED: "the chunk exceeded its step budget"}

_VECTOR, _MATRIX = types.float64[::1], types.float64[:, ::1]
#: The signature of a loop kernel ``rhs(t, x, c, out)`` (:func:`aurv_drake.fast.compiled.scalar_kernel`).
RHS_SIGNATURE = types.void(types.float64, _VECTOR, _VECTOR, _VECTOR)
RHS_TYPE = types.FunctionType(RHS_SIGNATURE)


#: numba's signature of :func:`integrate_mission`.
SIGNATURE = types.void(RHS_TYPE, _VECTOR, _VECTOR, _VECTOR, types.float64, types.float64, types.float64,
                       types.float64, _VECTOR, _MATRIX, _MATRIX, types.int64[::1], _VECTOR)


def integrate_mission(rhs, x0, c, ends, period, max_step, accuracy, max_steps_per_chunk,
                      times, states, chunk_states, chunk_steps, info):
    """Integrate ẋ = rhs(t, x, c) from ``x0`` at t = 0 through the chunk ``ends`` (module docstring).

    Writes the samples (every ``period`` from 0) to ``times``/``states`` (sample × state), the state and
    steps at every chunk end to ``chunk_states``/``chunk_steps``, and ``info`` = [status, samples,
    steps, time of the stop, chunks completed].  Plain Python here (a test runs it so, on a small
    loop); :func:`compiled_integrator` is this function in machine code.
    """
    n = x0.shape[0]
    x = x0.copy()
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    stage = np.empty(n)
    x1 = np.empty(n)
    t = 0.0
    h = 0.1 * max_step
    times[0] = 0.0
    states[0, :] = x
    samples = 1
    steps = 0
    status = 0
    for chunk in range(ends.shape[0]):
        end = ends[chunk]
        first_step = steps
        while t < end and status == 0:
            sample_time = samples * period
            target = min(sample_time, end)
            # one accepted step towards the target
            while True:
                remaining = target - t
                step = min(h, max_step)
                limited = step * 1.01 >= remaining
                if limited:
                    step = remaining
                rhs(t, x, c, k1)
                for i in range(n):
                    stage[i] = x[i] + 0.5 * step * k1[i]
                rhs(t + 0.5 * step, stage, c, k2)
                for i in range(n):
                    stage[i] = x[i] + step * (2.0 * k2[i] - k1[i])
                rhs(t + step, stage, c, k3)
                error = 0.0
                finite = True
                for i in range(n):
                    x1[i] = x[i] + step * (k1[i] + 4.0 * k2[i] + k3[i]) / 6.0
                    e = abs(x[i] + step * k2[i] - x1[i])
                    if not (math.isfinite(x1[i]) and math.isfinite(e)):
                        finite = False
                    elif e > error:
                        error = e
                if not finite:
                    status = 1
                    break
                grown = 5.0 * step if error == 0.0 else 0.9 * step * (accuracy / error) ** (1.0 / 3.0)
                grown = min(max(grown, 0.1 * step), 5.0 * step, max_step)
                if error <= accuracy:
                    t = target if limited else t + step
                    for i in range(n):
                        x[i] = x1[i]
                    h = max(h, grown) if limited else grown
                    break
                h = grown
                if h < 1e-14 * max(1.0, abs(t)):
                    status = 2
                    break
            if status != 0:
                break
            steps += 1
            if t == sample_time:
                times[samples] = t
                states[samples, :] = x
                samples += 1
            if steps - first_step > max_steps_per_chunk:
                status = 3
        if status != 0:
            break
        chunk_states[chunk, :] = x
        chunk_steps[chunk] = steps - first_step
        info[4] = chunk + 1
    info[0] = status
    info[1] = samples
    info[2] = steps
    info[3] = t


@lru_cache(maxsize=1)
def compiled_integrator():
    """:func:`integrate_mission` compiled by numba, once per machine: this module's own source is
    compiled into the package's kernel cache (:func:`aurv_drake.fast.kernels.compiled_functions`,
    verified before every load), so there is one cache, and it heals."""
    source = Path(__file__).read_text(encoding="utf-8")
    name = "aurv_missions_" + hashlib.sha256(source.encode()).hexdigest()[:24]
    (function,) = compiled_functions(name, source, ("integrate_mission",), SIGNATURE)
    return function


def loop_kernel(compiled: "CompiledLoop") -> tuple:
    """``(rhs, constants)``: the compiled scalar kernel of ``compiled``'s ẋ
    (:func:`~aurv_drake.fast.compiled.scalar_kernel`, compiled once per structure and machine) and the
    values it reads as ``c``."""
    kernel = scalar_kernel(compiled)
    (rhs,) = compiled_functions(kernel.name, kernel.source, ("rhs",), RHS_SIGNATURE)
    return rhs, kernel.constants


@dataclass(frozen=True)
class MissionRun:
    """A mission run by :func:`run_mission`: the samples ``times`` and ``states`` (state × sample), the
    integrator ``steps``, per completed chunk its end state (``chunk_states``, chunk × state) and steps,
    and how it ended: ``status`` (:data:`COMPLETED` or the reason it stopped) at ``stop_time`` [s]."""

    times: np.ndarray
    states: np.ndarray
    steps: int
    chunk_states: np.ndarray
    chunk_steps: np.ndarray
    status: int
    stop_time: float


def run_mission(rhs, constants: np.ndarray, x0: np.ndarray, ends, *, sample_period_s: float, max_step_s: float,
                target_accuracy: float, max_steps_per_chunk: float) -> MissionRun:
    """Run :func:`compiled_integrator` with the compiled kernel ``rhs`` and its ``constants`` from ``x0``.

    Raises
    ------
    ValueError
        ``ends`` not increasing from above 0 s, or a non-positive period, step or accuracy.
    """
    ends = np.ascontiguousarray(ends, dtype=float)
    if ends.ndim != 1 or not ends.size or not (ends[0] > 0.0 and np.all(np.diff(ends) > 0.0)):
        raise ValueError(f"run_mission: ends must increase from above 0 s, got {ends!r}")
    for name, value in (("sample_period_s", sample_period_s), ("max_step_s", max_step_s),
                        ("target_accuracy", target_accuracy)):
        if not value > 0.0:
            raise ValueError(f"run_mission: {name} must be > 0, got {value!r}")
    x0 = np.ascontiguousarray(x0, dtype=float)
    # Samples are taken while k · period <= the last end, which can hold for k = floor(end / period) + 1
    # (e.g. 43 · 0.1 == 4.3 but 4.3 / 0.1 = 42.99...): one spare row, or the machine code writes past the end.
    capacity = int(math.floor(ends[-1] / sample_period_s)) + 2
    times, states = np.empty(capacity), np.empty((capacity, x0.size))
    chunk_states, chunk_steps = np.empty((ends.size, x0.size)), np.zeros(ends.size, dtype=np.int64)
    info = np.zeros(5)
    compiled_integrator()(rhs, x0, np.ascontiguousarray(constants, dtype=float), ends, float(sample_period_s),
                      float(max_step_s), float(target_accuracy), float(max_steps_per_chunk), times, states,
                      chunk_states, chunk_steps, info)
    status, samples, steps = int(info[0]), int(info[1]), int(info[2])
    completed = int(info[4])
    return MissionRun(times=times[:samples].copy(), states=states[:samples].T.copy(), steps=steps,
                      chunk_states=chunk_states[:completed].copy(), chunk_steps=chunk_steps[:completed].copy(),
                      status=status, stop_time=float(info[3]))
