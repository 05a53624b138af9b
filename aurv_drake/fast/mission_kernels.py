"""Whole missions in machine code: Drake's error-controlled RK3 stepping, step for step.

The single-mission fast path (:func:`aurv_drake.simulation.simulate`) hands
the compiled loop to Drake's ``Simulator`` with a ``runge_kutta3``
integrator under error control, a maximum step, and a ``VectorLogSink``
publishing every sample period.  Drake then spends most of a mission in its
own stepping and event code, and in the loop's ẋ: 16-45 ms for the robust
state feedback's missions, 50-180 ms for ANFSMC's (through
:class:`~aurv_drake.fast.kernel_system.KernelSystem`'s Python callback).

:func:`run_mission` runs the same mission as one call of a numba function,
:data:`_MISSION`, compiled once per machine.  Its first argument is the
loop's kernel ``rhs`` (:func:`~aurv_drake.fast.kernel_system.kernel_source`, bit
for bit the ``SymbolicVectorSystem``'s ẋ; the very kernel a
:class:`~aurv_drake.fast.kernel_system.KernelSystem` calls, passed as a numba
first-class function).  :data:`_MISSION` performs Drake's (v1.51.1)
operations in Drake's order:

* ``Simulator::AdvanceTo`` to each end of the chunks in which :mod:`aurv_drake.simulation` checks a run:
  the next publish time from ``LeafSystem``'s ``GetNextSampleTime``
  (``ceil(t / period) * period``, one period later if not after t), then
  ``IntegratorBase::IntegrateNoFurtherThanTime``: the target (publish or
  chunk boundary, or ``t + h_max`` if that is 1.01 h_max short of it) and
  the time set to the target after a full step;
* ``IntegratorBase::StepOnceErrorControlledAtMost``: the ideal step (first
  0.1 h_max, ``RungeKutta3Integrator::DoInitialize``), limited to the
  target when within a factor 0.95 (or stretched to it within 1.001), and
  retried from the saved state while the error control rejects it;
* ``RungeKutta3Integrator::DoStep``: stages at t, t + h/2 and t + h, and the
  updates as ``VectorBase::DoPlusEqScaled`` computes them on a Diagram's
  state, ``x + ((0 + k₁ s₁) + k₂ s₂ + ...)``;  the error estimate
  ``|x₀ + h k_a - x₁|``;
* ``IntegratorBase::CalcStateChangeNorm`` (the states are all "misc", weight
  1: the largest error) and ``CalcAdjustedStepSize`` (safety 0.9, shrink 0.1
  to grow 5, hysteresis 0.9 / 1.2, ``pow(accuracy / error, 1/3)`` by the C
  library, the working minimum step ``max(1e-14, 1e-14 |t|)``).

So a mission gives the same samples, bit for bit, and the same step count as
Drake's ``Simulator`` (``tests/test_mission_kernels.py`` compares them on
every scenario and controller).  Where Drake's result would depend on what
this does not copy, the mission reports it and the caller runs Drake's
``Simulator`` instead: a NaN in an error estimate (Eigen's ``maxCoeff``
leaves its treatment open), a step below the working minimum (Drake
throws), a chunk over the step budget of the stall check (Drake finishes the
chunk first), or more samples than expected.

Measured (2-core machine, warm kernel cache): the integration of a Fig. 9
mission with the robust state feedback takes 1.4 ms here against about 60 ms
in Drake's ``Simulator``, of Fig. 5 0.4 against 35-70 ms (0.8 and 0.3 ms
with the kernel inlined, which would compile the integrator once per loop);
a complete ``simulate()`` of the 600 s Fig. 9 mission 14 against 40 ms
(building and compiling the Diagram is now most of it; benchmark key
``mission_3d_600s_seconds``).  The study's sensitivity grid (664 missions)
went from 25 to 12 s on one core.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from aurv_drake.fast.kernels import cache_directory, compiled_functions, is_cached, jit_forced

if TYPE_CHECKING:
    from aurv_drake.fast.compiled import CompiledLoop
    from aurv_drake.loops.scenarios import IntegratorSettings

__all__ = ["MissionRun", "mission_available", "run_mission", "COMPILE_AFTER_SIGHTINGS"]

#: Status of a mission: every chunk integrated / Drake's Simulator must run it (module docstring).
OK, FALLBACK = 0, 1
#: Part of a mission kernel's name: a new value retires the kernels of an older generator.
_FORMAT = "mission-2"
#: The sightings of a loop after which its mission kernel is compiled (see :func:`mission_available`).
COMPILE_AFTER_SIGHTINGS = 2

_MISSION = '''import math

import numpy as np


def mission(rhs, x0, c, ends, settings, states, times, chunk_states, chunk_steps, info):
    """One mission of the loop kernel ``rhs`` with constants ``c``, AdvanceTo each of ``ends`` in turn.

    ``settings`` = [sample period, h_max, accuracy, step budget per chunk, 1 / error order]; the
    samples go to ``times``/``states`` (sample, state), the state and steps of every chunk to
    ``chunk_states``/``chunk_steps``; ``info`` = [status, samples, steps].
    """
    period = settings[0]
    max_h = settings[1]
    accuracy = settings[2]
    budget = settings[3]
    exponent = settings[4]
    n = x0.shape[0]
    x = x0.copy()
    k1 = np.empty(n)
    ka = np.empty(n)
    kb = np.empty(n)
    xs = np.empty(n)
    x1 = np.empty(n)
    t = 0.0
    ideal = np.nan
    initial = max_h * 0.1
    for i in range(n):
        states[0, i] = x[i]
    times[0] = 0.0
    samples = 1
    steps = 0
    info[0] = 0
    for chunks in range(ends.shape[0]):
        boundary = ends[chunks]
        chunk_start = steps
        while True:
            # LeafSystem GetNextSampleTime (offset 0)
            if t < 0.0:
                publish = 0.0
            else:
                next_k = np.ceil(t / period)
                publish = 0.0 + next_k * period
                if publish <= t:
                    publish = 0.0 + (next_k + 1.0) * period
            # IntegratorBase::IntegrateNoFurtherThanTime(publish, inf, boundary)
            t0 = t
            candidate = 1          # 1 publish, 2 boundary, 3 time advanced
            target = publish
            if boundary < target:
                candidate = 2
                target = boundary
            max_time = t0 + max_h
            if (candidate == 2 and max_time < target) or (candidate != 2 and t0 + max_h * 1.01 < target):
                candidate = 3
                target = max_time
            h_max = target - t0
            # IntegratorBase::StepOnceErrorControlledAtMost(h_max)
            step = ideal
            if step != step:
                step = initial
            at_minimum = False
            while True:
                limited = False
                if h_max < 0.95 * step:
                    limited = True
                    step = h_max
                elif h_max < 1.001 * step:
                    step = h_max
                if max_h < step:
                    step = max_h
                h = step
                # RungeKutta3Integrator::DoStep(h)
                rhs(t0, x, c, k1)
                for i in range(n):
                    xs[i] = x[i] + (0.0 + k1[i] * (h / 2))
                rhs(t0 + h / 2, xs, c, ka)
                for i in range(n):
                    xs[i] = x[i] + ((0.0 + k1[i] * (-h)) + ka[i] * (2 * h))
                t1 = t0 + h
                rhs(t1, xs, c, kb)
                h6 = h / 6.0
                error = 0.0
                finite = True
                for i in range(n):
                    x1[i] = x[i] + (((0.0 + k1[i] * h6) + ka[i] * (4 * h6)) + kb[i] * h6)
                    e = abs((x[i] + h * ka[i]) + -1.0 * x1[i])
                    if not (abs(k1[i]) < np.inf and abs(ka[i]) < np.inf and abs(kb[i]) < np.inf
                            and abs(x1[i]) < np.inf and e < np.inf):
                        finite = False
                    elif e > error:
                        error = e
                if not finite:
                    info[0] = 1     # a non-finite value: Drake's evaluator may throw, Eigen's max is open
                    break
                # IntegratorBase::CalcAdjustedStepSize(error, h)
                if error == 0.0:
                    new = 5.0 * h
                else:
                    new = 0.9 * h * math.pow(accuracy / error, exponent)
                if new > h:
                    at_minimum = False
                    if new < 1.2 * h:
                        new = h
                if new < h and at_minimum:
                    succeeded = True
                    new = h
                else:
                    if new < h:
                        if error <= accuracy:
                            new = h
                        else:
                            shrunk = 0.9 * h
                            if shrunk < new:
                                new = shrunk
                    grow = 5.0 * h
                    if grow < new:
                        new = grow
                    least = 0.1 * h
                    if new < least:
                        new = least
                    if max_h < new:
                        new = max_h
                    working = abs(t1) * 1e-14
                    if working < 1e-14:
                        working = 1e-14
                    if new < working and new < h:
                        info[0] = 1         # Drake throws: below the working minimum step
                        break
                    if new < working:
                        new = working
                    succeeded = new >= h
                    if new == working:
                        at_minimum = True
                        if new < h:
                            succeeded = False
                if succeeded:
                    if not limited:
                        ideal = new
                    for i in range(n):
                        x[i] = x1[i]
                    t = t1
                    break
                step = new
            if info[0] != 0:
                break
            steps += 1
            if step == h_max or t >= target:
                t = target
                if candidate == 1:
                    if samples >= times.shape[0]:
                        info[0] = 1
                        break
                    times[samples] = t
                    for i in range(n):
                        states[samples, i] = x[i]
                    samples += 1
            if steps - chunk_start > budget:
                info[0] = 1             # Drake finishes the chunk before its stall check
                break
            if t >= boundary:
                break
        if info[0] != 0:
            break
        for i in range(n):
            chunk_states[chunks, i] = x[i]
        chunk_steps[chunks] = steps - chunk_start
    info[1] = samples
    info[2] = steps
'''


@dataclass(frozen=True)
class MissionRun:
    """A mission run by :func:`run_mission`: ``times`` (samples), ``states`` (state × sample, as
    Drake's log), ``steps`` (integrator steps), and per chunk end the ``chunk_states`` (chunk × state)
    and ``chunk_steps``."""

    times: np.ndarray
    states: np.ndarray
    steps: int
    chunk_states: np.ndarray
    chunk_steps: np.ndarray


def _mission_function():
    """The mission integrator, compiled once per machine (its first argument: any loop kernel ``rhs``)."""
    from numba import types

    name = "aurv_mission_" + hashlib.sha256((_FORMAT + _MISSION).encode()).hexdigest()[:24]
    vector, matrix = types.float64[::1], types.float64[:, ::1]
    rhs = types.FunctionType(types.void(types.float64, vector, vector, vector))
    signature = types.void(rhs, vector, vector, vector, vector, matrix, vector, matrix, types.int64[::1],
                           types.int64[::1])
    (mission,) = compiled_functions(name, _MISSION, ("mission",), signature)
    return mission


def _settings_supported(settings: "IntegratorSettings") -> bool:
    return settings.scheme == "runge_kutta3"


def mission_available(compiled: "CompiledLoop", settings: "IntegratorSettings") -> bool:
    """Whether :func:`run_mission` runs ``compiled`` (else Drake's ``Simulator`` does, same numbers).

    For the ``runge_kutta3`` scheme only.  ``AURV_DRAKE_JIT=0`` / ``=1``
    forces the answer.  Otherwise the loop's kernel is compiled on its
    :data:`COMPILE_AFTER_SIGHTINGS`-th sighting on this machine (counted by
    marker files in the kernel cache, so every process of a study counts
    the same loops), and used whenever it is compiled (a
    :class:`~aurv_drake.fast.kernel_system.KernelSystem` compiles the same one).
    Compiling takes 0.3-0.6 s for the state feedback's loops and 2-6 s for
    ANFSMC's, once per machine; a mission then costs a few milliseconds
    instead of Drake's 16-180, so a loop seen once (a test, the report's
    replay) is not worth it, and one seen again (the study's grid runs each
    setting's loops at four polytope vertices and both conditions) is.
    """
    if not _settings_supported(settings):
        return False
    forced = jit_forced()
    if forced is not None:
        return forced
    from aurv_drake.fast.kernel_system import kernel_source

    name = kernel_source(compiled).name
    if is_cached(name):
        return True
    directory = cache_directory()
    if directory is None:
        return False
    marks = [directory / f"{name}.seen{i}" for i in range(1, COMPILE_AFTER_SIGHTINGS)]
    for mark in marks:
        if not mark.exists():
            mark.touch()
            return False
    return True


def run_mission(compiled: "CompiledLoop", ends, settings: "IntegratorSettings",
                max_steps_per_chunk: float) -> MissionRun | None:
    """``compiled`` from its initial state at t = 0 as Drake's ``Simulator`` runs it (module docstring)
    with ``AdvanceTo`` each of the chunk ``ends`` [s] in turn; None where Drake's ``Simulator`` must run
    it instead (``max_steps_per_chunk``: a chunk with more steps is one).

    Raises
    ------
    ValueError
        A scheme other than ``runge_kutta3``, or ``ends`` not increasing from above 0.
    """
    if not _settings_supported(settings):
        raise ValueError(f"run_mission: IntegratorSettings.scheme must be 'runge_kutta3', got {settings.scheme!r}")
    ends = np.ascontiguousarray(ends, dtype=float)
    if ends.ndim != 1 or not ends.size or not (ends[0] > 0.0 and np.all(np.diff(ends) > 0.0)):
        raise ValueError(f"run_mission: ends must increase from above 0 s, got {ends!r}")
    from aurv_drake.fast.kernel_system import _SIGNATURE, kernel_source

    kernel = kernel_source(compiled)
    (rhs,) = compiled_functions(kernel.name, kernel.source, ("rhs",), _SIGNATURE)
    mission = _mission_function()
    x0 = np.ascontiguousarray(compiled.initial_state, dtype=float)
    period = float(settings.sample_period_s)
    capacity = int(math.ceil(ends[-1] / period)) + 2
    states = np.empty((capacity, x0.size))
    times = np.empty(capacity)
    chunk_states = np.empty((ends.size, x0.size))
    chunk_steps = np.zeros(ends.size, dtype=np.int64)
    info = np.zeros(3, dtype=np.int64)
    values = np.array([period, settings.max_step_s, settings.target_accuracy, max_steps_per_chunk, 1.0 / 3])
    mission(rhs, x0, np.ascontiguousarray(kernel.constants, dtype=float), ends, values, states, times,
            chunk_states, chunk_steps, info)
    if info[0] != OK:
        return None
    samples = int(info[1])
    return MissionRun(times=times[:samples].copy(), states=states[:samples].T.copy(), steps=int(info[2]),
                      chunk_states=chunk_states, chunk_steps=chunk_steps)
