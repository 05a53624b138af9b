"""The compiled loop's ẋ in machine code, as one LeafSystem for Drake's ``Simulator``.

(A fast-path mission usually runs as a whole in machine code instead,
:mod:`aurv_drake.fast.mission_kernels`, which calls the same kernel ``rhs``; this
system is the fast path on Drake's ``Simulator``: another integration
scheme, a loop whose mission kernel is not compiled yet, or a mission Drake
must run itself.)

:meth:`CompiledLoop.symbolic_system <aurv_drake.fast.compiled.CompiledLoop.symbolic_system>`
hands the closed loop's right-hand side to Drake as a ``SymbolicVectorSystem``.
Drake evaluates such an expression node by node, and a sub-expression shared
by several parents once per parent: the Fig. 9 loop with ANFSMC has 963
distinct operations but costs 178 µs per evaluation (the robust state
feedback: 103 operations, 9 µs).

:class:`KernelSystem` evaluates the *same* expressions as one numba function
``rhs(t, x, c, out)``, emitted by the walk of :mod:`aurv_drake.fast.compiled`
(each distinct sub-expression once, scalar code).  Its constants ``c`` (gains,
limits, coefficients folded by ``ToSymbolic()``) are a numeric parameter of
its Context, not literals of the code, so loops that differ only in their
values share one kernel: the source depends on the expressions' structure
only (:func:`kernel_source`).  Each operation is the IEEE operation Drake's
evaluator performs, in the same order (a sum as ``constant + term *
coefficient + ...``, every power by the C library's ``pow``: the emitter's
``drake=True`` mode), and the transcendental functions are the C library's
in both, so ẋ is bit-for-bit that of the
``SymbolicVectorSystem`` (``tests/test_kernel_system.py``): the error-controlled
integrator takes the same steps and every sampled state is the same.  Which
of the two a run uses changes its speed, never a number.

Measured (2-core machine, one evaluation of ẋ, kernel against
``SymbolicVectorSystem``): Fig. 9 with ANFSMC 9.9 against 157 µs, Fig. 7 with
ANFSMC 5.1 against 51 µs, Fig. 8 with the corrected law 7.6 against 63 µs,
Fig. 9 with the robust state feedback 7.7 against 9.1 µs, Fig. 5 with it 4.7
against 1.6 µs: the kernel's cost is mostly its Python callback, Drake's
grows with the expressions.  Compiling takes about 0.5 s plus 2 ms per
operation (ANFSMC 2.2 s) and is cached on disk like the batch kernels
(:func:`aurv_drake.fast.kernels.cache_directory`; loading takes 0.3 s for a
process's first kernel, numba's start, then 5-15 ms).  So :func:`fast_system`
measures the ``SymbolicVectorSystem`` (30 evaluations) and takes the kernel
only where it is much faster (:data:`COMPILE_US`).  On the study's
sensitivity grid (16 jobs per controller, 13 missions each): the robust state
feedback 5.8 s on the ``SymbolicVectorSystem`` against 9.3 s with every
kernel forced, ANFSMC 50 s against 6.3 s.

The system is for ``float`` only: the readable Diagram of
:func:`aurv_drake.loops.diagrams.scenario_loop` (and the ``SymbolicVectorSystem``)
convert to AutoDiff and symbolic scalars.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from aurv_drake.fast.kernels import HELPERS, compiled_functions, jit_forced

if TYPE_CHECKING:
    from aurv_drake.fast.compiled import CompiledLoop

__all__ = ["COMPILE_US", "symbolic_cost_us", "KernelSource", "kernel_source", "KernelSystem", "fast_system"]

#: A loop whose SymbolicVectorSystem costs at least this [µs] per evaluation runs on its kernel
#: (compiled once per machine, 0.5-2.5 s, then loaded): the study's ANFSMC loops (50-160 µs) and those
#: of the corrected law on Figs. 8-9 and of the state feedback on Fig. 8 (20-65 µs), whose missions it
#: runs dozens of times.  Below, the kernel (5-10 µs, mostly its Python callback) gains too little:
#: the state feedback on Figs. 5-7 costs 1.6 µs on Drake's evaluator, on Fig. 9 9 µs.
COMPILE_US = 20.0
_SIGNATURE = "void(float64, float64[::1], float64[::1], float64[::1])"
#: Part of a kernel's name: a new value retires the kernels cached by an older generator.
_FORMAT = "rhs-3"


@dataclass(frozen=True, eq=False)
class KernelSource:
    """The kernel of a loop's ẋ: ``source`` (a module defining ``rhs``), the ``constants`` it reads
    as ``c`` and its number of ``operations``; its :attr:`name` comes from the source."""

    source: str
    constants: np.ndarray
    operations: int

    @property
    def name(self) -> str:
        return "aurv_rhs_" + hashlib.sha256((_FORMAT + self.source).encode()).hexdigest()[:24]


def kernel_source(compiled: "CompiledLoop") -> KernelSource:
    """The scalar code of ``compiled``'s ẋ with its constants as the argument ``c`` (module docstring)."""
    from aurv_drake.fast.compiled import _Emitter, check_distinct_names

    cached = compiled._cache.get("kernel-source")
    if cached is not None:
        return cached
    indent = "    "
    check_distinct_names([compiled.time, *compiled.state_variables])
    variables = {compiled.time.get_id(): "t"}
    variables.update({v.get_id(): f"x_{i}" for i, v in enumerate(compiled.state_variables)})
    emitter = _Emitter(variables, scalar=True, indent=indent, drake=True)
    results = [emitter.emit(e) for e in compiled.dynamics_at()]
    body = ([f"{indent}x_{i} = x[{i}]" for i in range(compiled.num_states)]
            + [f"{indent}c_{k} = c[{k}]" for k in range(len(emitter.constants))] + emitter.lines
            + [f"{indent}out[{i}] = {r}" for i, r in enumerate(results)])
    source = "\n".join(["import math", "import numba", "import numpy as np", "", HELPERS, "", "def rhs(t, x, c, out):"] + body)
    kernel = KernelSource(source + "\n", np.array(emitter.constants, dtype=float), len(emitter.lines))
    compiled._cache["kernel-source"] = kernel
    return kernel


class KernelSystem(LeafSystem):
    """The closed loop compiled from its Diagram, ẋ evaluated by a numba kernel (module docstring).

    Ports
    -----
    output ``"state"``: the closed-loop state (the Diagram's continuous state, Context order).

    Context
    -------
    continuous state: the loop's state (default: the Diagram's default state);
    numeric parameter 0, ``"constants"``: the values the kernel reads as ``c``.

    Parameters
    ----------
    compiled : the :class:`~aurv_drake.fast.compiled.CompiledLoop`.
    source : its :func:`kernel_source` (computed if not given).

    Examples
    --------
    Any closed loop without free inputs, e.g. Fig. 9 with ANFSMC, on Drake's ``Simulator``:

    >>> from pydrake.systems.analysis import Simulator
    >>> from aurv_drake.model.anfsmc import anfsmc_controller_factory
    >>> from aurv_drake.fast.compiled import compile_loop
    >>> from aurv_drake.loops.diagrams import scenario_loop
    >>> from aurv_drake.loops.scenarios import CircleScenario
    >>> compiled = compile_loop(scenario_loop(CircleScenario(), anfsmc_controller_factory()))
    >>> simulator = Simulator(KernelSystem(compiled))      # compiles once, then loads from the cache
    >>> simulator.AdvanceTo(10.0)                           # doctest: +SKIP
    """

    def __init__(self, compiled: "CompiledLoop", source: KernelSource | None = None):
        super().__init__()
        source = source or kernel_source(compiled)
        (self._rhs,) = compiled_functions(source.name, source.source, ("rhs",), _SIGNATURE)
        self.state_names = compiled.state_names
        self.parameter_names = {0: tuple(f"c{i}" for i in range(source.constants.size))}
        self._size = compiled.num_states
        state = self.DeclareContinuousState(BasicVector(np.asarray(compiled.initial_state, dtype=float)))
        self.DeclareNumericParameter(BasicVector(np.asarray(source.constants, dtype=float)))
        self.DeclareStateOutputPort("state", state)

    def DoCalcTimeDerivatives(self, context, derivatives):
        out = np.empty(self._size)
        self._rhs(context.get_time(), context.get_continuous_state_vector().CopyToVector(),
                  context.get_numeric_parameter(0).CopyToVector(), out)
        derivatives.SetFromVector(out)


def symbolic_cost_us(system, state) -> float:
    """The measured cost [µs] of one evaluation of ẋ on ``system`` (a ``SymbolicVectorSystem``) at
    ``state``: the best of three rounds of ten."""
    context = system.CreateDefaultContext()
    context.SetContinuousState(state)
    derivatives = system.AllocateTimeDerivatives()
    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(10):
            system.CalcTimeDerivatives(context, derivatives)
        best = min(best, (time.perf_counter() - start) / 10)
    return best * 1e6


def fast_system(compiled: "CompiledLoop"):
    """The single-mission fast path's system: a :class:`KernelSystem` where it is faster, else
    :meth:`compiled.symbolic_system() <aurv_drake.fast.compiled.CompiledLoop.symbolic_system>`; the same
    numbers either way.  Its one output port is the closed-loop state.

    The ``SymbolicVectorSystem``'s cost per evaluation is measured
    (:func:`symbolic_cost_us`); where it is at least :data:`COMPILE_US` the
    kernel is compiled (or loaded from the cache), else the
    ``SymbolicVectorSystem`` is kept.  ``AURV_DRAKE_JIT=0`` / ``=1`` forces
    the answer.
    """
    forced = jit_forced()
    if forced is not None:
        return KernelSystem(compiled) if forced else compiled.symbolic_system()
    symbolic = compiled.symbolic_system()
    try:
        cost = symbolic_cost_us(symbolic, compiled.initial_state)
    except (RuntimeError, ValueError):     # e.g. Drake's "Division by zero": the run reports it as it fails
        return symbolic
    return symbolic if cost < COMPILE_US else KernelSystem(compiled)
