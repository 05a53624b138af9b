"""Fixed-step batch integration of a closed loop and the choice of its step.

Used by :mod:`aurv_drake.fast.monte_carlo` (and re-exported there): one numpy integration of a
:class:`aurv_drake.fast.compiled.CompiledLoop` on arrays (state ``(num_states, batch)``, varied
parameters ``(m, batch)``).  :func:`choose_step` is :func:`step_from_passes` of
:func:`stable_candidates`, a boolean per candidate step, True where it is stable for every draw
given.  A candidate is stable for a set of draws if and only if it is stable for each of them, so
the pass vectors of any partition of a batch combine by logical AND: a job's step is the same
whatever its chunking (the Monte Carlo engine computes the pass vector chunk by chunk and chooses
once).  Why a fixed step, and what it costs in accuracy, is in :mod:`aurv_drake.fast.monte_carlo`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from aurv_drake.fast.compiled import CompiledLoop
from aurv_drake.fast.kernels import jit_loop

__all__ = [
    "FixedStepResult",
    "integrate_fixed_step",
    "stability_function",
    "closed_loop_eigenvalues",
    "choose_step",
    "step_candidates",
    "stable_candidates",
    "step_from_passes",
]

#: Right-hand-side evaluations per step of each fixed-step method.
_STAGES = {"rk4": 4, "rk3": 3}

@dataclass(frozen=True)
class FixedStepResult:
    """Output of :func:`integrate_fixed_step`.

    Attributes
    ----------
    final_state : ndarray, shape (num_states, batch)
    failed : ndarray of bool, shape (batch,)
        The draw left the bounds or went non-finite (its state is frozen).
    failure_time : ndarray, shape (batch,)
        First time [s] at which it did (inf where not failed).
    steps : int
    step_s : float
    """

    final_state: np.ndarray
    failed: np.ndarray
    failure_time: np.ndarray
    steps: int
    step_s: float


def integrate_fixed_step(loop: CompiledLoop, duration: float, batch: int, *, step: float = 0.5,
                         method: str = "rk4", initial_state: np.ndarray | None = None,
                         parameters: np.ndarray | None = None,
                         observers: Sequence = (), observe_every: int = 1,
                         bounds: Callable[[np.ndarray], np.ndarray] | None = None,
                         compiled: bool = False) -> FixedStepResult:
    """Integrate ``loop`` for ``batch`` draws with a fixed-step Runge-Kutta method.

    Parameters
    ----------
    loop : CompiledLoop
        The closed loop compiled from its Diagram.
    duration : float
        Final time [s]; the step is ``duration / round(duration / step)``.
    batch : int
    step : float
        Nominal step [s].
    method : {"rk4", "rk3"}
        Classical RK4, or Kutta's third-order method (3 evaluations per step).
    initial_state : ndarray, shape (num_states,) or (num_states, batch), optional
    parameters : ndarray, shape (m, batch) or (m,), optional
        Values of the loop's varied parameters (default: the Diagram's).
    observers : sequence
        Objects with ``ports`` (the ``"system.port"`` s they read) and
        ``observe(m, t, x, outputs, failed)``, called at the observation
        times ``t_m = m · observe_every · h`` (m = 0, 1, ...) with the state
        and those outputs there (computed with the first stage's derivative
        in one compiled function).
    observe_every : int
        Steps between observations (e.g. 2 with h = 0.25 s keeps a 0.5 s
        observation grid); ``round(duration / step)`` must be a multiple of it.
    bounds : callable, optional
        ``bounds(x) -> bool (batch,)``, True where the draw is still valid.
    compiled : bool
        Evaluate the loop with its batch kernel (:func:`aurv_drake.fast.kernels.jit_loop`: compiled
        once per machine, then loaded from the cache) instead of numpy: faster on large loops and
        batches, the same numbers bit for bit.

    Returns
    -------
    FixedStepResult
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive finite number of seconds, got {duration!r}")
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step must be a positive finite number of seconds, got {step!r}")
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch!r}")
    if method not in _STAGES:
        raise ValueError(f"method must be one of {sorted(_STAGES)}, got {method!r}")
    n = loop.num_states
    steps = max(1, int(round(duration / step)))
    h = duration / steps
    if observe_every < 1 or steps % observe_every:
        raise ValueError(f"observe_every = {observe_every!r} must divide the {steps} steps")
    x0 = loop.initial_state if initial_state is None else np.asarray(initial_state, dtype=float)
    x = np.array(np.broadcast_to(x0.reshape(n, -1) if x0.ndim == 1 else x0, (n, batch)), dtype=float)
    p = None
    if parameters is not None:
        p = np.asarray(parameters, dtype=float)
        p = p.reshape(p.shape[0], -1)
        if p.shape[1] not in (1, batch):
            raise ValueError(f"parameters need shape (m, {batch}) or (m,), got {np.shape(parameters)}")
    ports = tuple(dict.fromkeys(port for observer in observers for port in getattr(observer, "ports", ())))
    failed = np.zeros(batch, dtype=bool)
    failure_time = np.full(batch, np.inf)

    jit = jit_loop(loop, ports) if compiled else None       # the same numbers, bit for bit

    def rate(t, state, want_outputs=False):
        if jit is not None:
            xdot, outputs = jit.evaluate(t, state, p) if want_outputs else (jit.rhs(t, state, p), {})
        elif want_outputs:
            xdot, outputs = loop.evaluate(t, state, p, ports)
        else:
            xdot, outputs = loop.rhs(t, state, p), {}
        if xdot.shape != (n, batch):
            xdot = np.array(np.broadcast_to(xdot.reshape(n, -1), (n, batch)))
        if failed.any():
            xdot[:, failed] = 0.0
        return xdot, outputs

    def finite_columns(a):
        return np.all(np.isfinite(a), axis=0)

    def flag(bad, t):
        new = bad & ~failed
        if new.any():
            failed[new] = True
            failure_time[new] = t
        return new

    with np.errstate(all="ignore"):
        for k in range(steps + 1):
            t = k * h
            observed = k % observe_every == 0
            k1, outputs = rate(t, x, want_outputs=bool(observers) and observed)
            bad = ~finite_columns(k1)
            if bounds is not None:
                bad |= ~bounds(x)
            if flag(bad, t).any():
                k1[:, failed] = 0.0
            if observed:
                for observer in observers:
                    observer.observe(k // observe_every, t, x, outputs, failed)
            if k == steps:
                break
            if method == "rk4":
                k2, _ = rate(t + 0.5 * h, x + (0.5 * h) * k1)
                k3, _ = rate(t + 0.5 * h, x + (0.5 * h) * k2)
                k4, _ = rate(t + h, x + h * k3)
                new_x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            else:
                k2, _ = rate(t + 0.5 * h, x + (0.5 * h) * k1)
                k3, _ = rate(t + h, x + h * (2.0 * k2 - k1))
                new_x = x + (h / 6.0) * (k1 + 4.0 * k2 + k3)
            broken = flag(~finite_columns(new_x), t + h)
            if broken.any():
                new_x[:, broken] = x[:, broken]
            x = new_x
    return FixedStepResult(final_state=x, failed=failed, failure_time=failure_time, steps=steps, step_s=h)


def stability_function(method: str, z):
    """R(z) of the fixed-step method: one step maps x to R(h λ) x on ẋ = λ x."""
    z = np.asarray(z, dtype=complex)
    if method == "rk4":
        return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    if method == "rk3":
        return 1 + z + z**2 / 2 + z**3 / 6
    raise ValueError(f"method must be one of {sorted(_STAGES)}, got {method!r}")


def closed_loop_eigenvalues(loop: CompiledLoop, x: np.ndarray, t: float = 0.0,
                            parameters: np.ndarray | None = None, ports: Sequence[str] = (),
                            compiled: bool = False) -> np.ndarray:
    """Eigenvalues of the closed-loop Jacobian ∂ẋ/∂x at ``(t, x)`` for every draw.

    Central differences on the compiled right-hand side (2 n batch
    evaluations; only the step choice uses them, and a symbolic Jacobian of
    the ANFSMC loop costs more than the whole batch), then
    ``numpy.linalg.eigvals`` per draw.  ``compiled``: the right-hand side of
    the loop's batch kernel with the outputs of ``ports``
    (:func:`~aurv_drake.fast.kernels.jit_loop`, the one a compiled
    :func:`integrate_fixed_step` uses), else numpy's; the same numbers.

    Returns
    -------
    ndarray, shape (batch, num_states), complex
    """
    x = np.asarray(x, dtype=float)
    n, batch = x.shape
    rhs = jit_loop(loop, ports).rhs if compiled else loop.rhs
    p = None if parameters is None else np.asarray(parameters, dtype=float)
    p = None if p is None else p.reshape(p.shape[0], -1)
    eigenvalues = np.zeros((batch, n), dtype=complex)
    # In blocks of draws: a draw's Jacobian does not depend on the other draws (every operation is
    # elementwise), and the arrays of a block are reused memory (one of 1,000 draws of the ANFSMC loop,
    # 36 MB, is fresh pages every time: 0.5 s of page faults on the study's machine).
    for start in range(0, batch, _EIGENVALUE_BLOCK):
        cut = slice(start, min(batch, start + _EIGENVALUE_BLOCK))
        block_p = p if p is None or p.shape[1] == 1 else p[:, cut]
        eigenvalues[cut] = _block_eigenvalues(rhs, t, x[:, cut], block_p)
    return eigenvalues


#: Draws per block of :func:`closed_loop_eigenvalues`.
_EIGENVALUE_BLOCK = 128


def _block_eigenvalues(rhs, t: float, x: np.ndarray, parameters) -> np.ndarray:
    n, batch = x.shape
    columns = np.empty((n, n, batch))          # columns[:, j] = ∂ẋ/∂x_j, every draw
    with np.errstate(all="ignore"):
        for j in range(n):
            delta = 1e-6 * np.fmax(1.0, np.abs(x[j]))
            plus, minus = x.copy(), x.copy()
            plus[j] += delta
            minus[j] -= delta
            columns[:, j] = (rhs(t, plus, parameters) - rhs(t, minus, parameters)) / (2.0 * delta)
    jacobian = columns.transpose(2, 0, 1)
    finite = np.all(np.isfinite(jacobian), axis=(1, 2))
    eigenvalues = np.zeros((batch, n), dtype=complex)
    if finite.any():
        eigenvalues[finite] = np.linalg.eigvals(jacobian[finite])
    return eigenvalues


def step_candidates(sample_period: float, *, methods: Sequence[str] = ("rk3", "rk4"),
                    max_subdivisions: int = 16) -> list[tuple[str, float, int]]:
    """The candidate steps ``(method, h = sample_period / k, k)``, cheapest first.

    Cost = right-hand-side evaluations per sample period (``k`` times the
    method's stages); ties keep the order of ``(k, method)``.
    """
    if not (math.isfinite(sample_period) and sample_period > 0):
        raise ValueError(f"sample_period must be a positive finite number of seconds, got {sample_period!r}")
    if max_subdivisions < 1:
        raise ValueError(f"max_subdivisions must be >= 1, got {max_subdivisions!r}")
    for method in methods:
        if method not in _STAGES:
            raise ValueError(f"methods entries must be in {sorted(_STAGES)}, got {method!r}")
    ranked = sorted((k * _STAGES[m], k, m) for m in methods for k in range(1, max_subdivisions + 1))
    return [(method, sample_period / k, k) for _, k, method in ranked]


def stable_candidates(eigenvalues: np.ndarray, sample_period: float, *, methods: Sequence[str] = ("rk3", "rk4"),
                      max_subdivisions: int = 16, damping: float = 0.95) -> np.ndarray:
    """Which of :func:`step_candidates` integrate every given mode stably.

    A candidate passes if, for every eigenvalue λ with Re λ < 0 and
    |h λ| > 1 (a mode the step does not resolve), |R(h λ)| <= ``damping``.

    Returns
    -------
    ndarray of bool, shape (len(step_candidates(...)),)
        The pass vector; the AND of the pass vectors of disjoint sets of
        draws is the pass vector of their union.
    """
    eigenvalues = np.asarray(eigenvalues, dtype=complex).ravel()
    eigenvalues = eigenvalues[np.isfinite(eigenvalues) & (eigenvalues.real < 0)]
    passes = []
    for method, h, _ in step_candidates(sample_period, methods=methods, max_subdivisions=max_subdivisions):
        z = h * eigenvalues
        unresolved = np.abs(z) > 1.0
        passes.append(bool(not unresolved.any()
                           or np.all(np.abs(stability_function(method, z[unresolved])) <= damping)))
    return np.array(passes, dtype=bool)


def step_from_passes(passes: np.ndarray, sample_period: float, *, methods: Sequence[str] = ("rk3", "rk4"),
                     max_subdivisions: int = 16) -> tuple[str, float, int]:
    """The cheapest candidate whose entry of the pass vector ``passes`` is True.

    Raises
    ------
    ValueError
        If none passes.
    """
    candidates = step_candidates(sample_period, methods=methods, max_subdivisions=max_subdivisions)
    passes = np.asarray(passes, dtype=bool)
    if passes.shape != (len(candidates),):
        raise ValueError(f"passes must have shape ({len(candidates)},), got {passes.shape}")
    for ok, candidate in zip(passes, candidates):
        if ok:
            return candidate
    raise ValueError(f"no fixed step of {tuple(methods)} down to {sample_period / max_subdivisions:g} s is stable "
                     "for every draw")


def choose_step(eigenvalues: np.ndarray, sample_period: float, *, methods: Sequence[str] = ("rk3", "rk4"),
                max_subdivisions: int = 16, damping: float = 0.95) -> tuple[str, float, int]:
    """The cheapest (method, h = sample_period / k) that integrates every mode stably.

    A step is accepted if, for every eigenvalue λ with Re λ < 0 and
    |h λ| > 1 (a mode the step does not resolve), the method damps it:
    |R(h λ)| <= ``damping``.  Resolved modes (|h λ| <= 1) are integrated
    accurately by RK3 and RK4 alike.  Cost = evaluations per sample period.
    Equal to ``step_from_passes(stable_candidates(eigenvalues, ...))``.

    Returns
    -------
    (method, h, k)
        With ``h = sample_period / k``.

    Raises
    ------
    ValueError
        If no candidate with k <= ``max_subdivisions`` passes.
    """
    passes = stable_candidates(eigenvalues, sample_period, methods=methods, max_subdivisions=max_subdivisions,
                               damping=damping)
    if passes.any():
        return step_from_passes(passes, sample_period, methods=methods, max_subdivisions=max_subdivisions)
    eigenvalues = np.asarray(eigenvalues, dtype=complex).ravel()
    eigenvalues = eigenvalues[np.isfinite(eigenvalues) & (eigenvalues.real < 0)]
    raise ValueError(f"no fixed step of {methods} down to {sample_period / max_subdivisions:g} s is stable "
                     f"for the fastest mode |λ| = {np.abs(eigenvalues).max():.3g} 1/s")
