"""The compiled loop's batch right-hand side as machine code: kernels over the draws.

:class:`~aurv_drake.fast.compiled.CompiledLoop` evaluates its expressions with numpy
on ``(n, batch)`` arrays: each distinct sub-expression is one numpy operation
on the whole batch.  For a large loop on a modest batch that is mostly numpy's
per-operation overhead (the Fig. 9 ANFSMC loop: about 1,000 operations per
evaluation).  :func:`jit_loop` turns the *same* expressions, emitted by the
same walk (:class:`aurv_drake.fast.compiled._Emitter` with ``scalar=True``), into
loops over the draws, compiled as 4-lane SIMD code
(:mod:`aurv_drake.fast.vector_kernels`) or, outside its subset, by numba::

    for j in range(batch):
        x_0 = x[0, j]; ...          # the draw's state and parameters
        e0 = ...; e1 = ...          # every sub-expression once, in numpy's order
        out[i, j] = ...

The kernels do the arithmetic (the same IEEE operations in the same order, and
``abs``, ``sqrt``, ``floor``, ``ceil``, ``min``, ``max`` with numpy's rules for
NaN and signed zeros).  numpy's own transcendental functions (its SIMD ``exp``,
``tanh``, ``arctan`` ... differ from the C library's in the last bit) are left
to numpy: a sub-expression's level is the number of such calls it depends on in
a chain, kernel stage k computes level k, and between stages numpy applies the
calls to whole rows (:func:`kernel_plan`).  Where numpy's function *is* the C
library's (on the study's machine ``np.cos`` and ``np.sin``, scalar libm calls
of about 15 ns each, 26 of the 33 such values per draw of the Fig. 9 ANFSMC
loop), the kernels call it themselves (:func:`kernel_evaluated` checks this
per machine), and a call whose argument is a clamp such as ``π · min(max(u,
-1), 1)`` takes numpy's value at the clamp's bounds from a table instead of
computing it again (about half of the ANFSMC loop's cosines are saturated
fuzzy memberships; :func:`saturation_values`; both in
:mod:`aurv_drake.fast.kernel_libm`).  So the results are
bit-identical to the numpy path's (``tests/test_kernels.py``; a NaN may differ
in its sign bit, which no result keeps): which path a batch takes changes its
speed, never a number.

Measured (2-core machine, best of 5, per evaluation of ẋ and the metric
outputs near the initial state; the stages as SIMD code,
:mod:`aurv_drake.fast.vector_kernels`, or as numba loops):

=======================  ================  ===================  ===================  ===================
loop                     draws             numpy [ms]           vector stages [ms]   numba stages [ms]
=======================  ================  ===================  ===================  ===================
Fig. 9, state feedback   10 / 250 / 1,000  0.11 / 0.13 / 0.23   0.009 / 0.024 / 0.07  0.004 / 0.021 / 0.07
Fig. 9, ANFSMC           10 / 250 / 1,000  0.75 / 1.07 / 2.0    0.012 / 0.074 / 0.51  0.010 / 0.142 / 0.68
=======================  ================  ===================  ===================  ===================

A call costs about 10 µs however few the draws (numpy's steps, ctypes); per
draw, 1,000 draws cost more than 250 (the arrays leave the L2 cache, hence
the Monte Carlo's blocks, :func:`aurv_drake.fast.monte_carlo.block_draws`).
Compiling the vector stages costs about 0.05 s plus 0.65 ms per operation
(state feedback 0.11 s, ANFSMC 0.64-0.70 s), numba's about 1 s plus 5 ms
(2.3 s and 6.4 s; used only for a plan outside the vector subset or with
``AURV_DRAKE_VECTOR=0``), so :func:`jit_loop` compiles only when the batch's
work repays it (or the kernel is already cached); the machine code is cached
on disk (in :func:`cache_directory`): a later run, or a pool worker, loads it.
``AURV_DRAKE_JIT=0`` never compiles, ``=1`` always does.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import sys
import tempfile
import threading
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from aurv_drake.fast.kernel_libm import kernel_evaluated, look_up_saturation, saturation_values

if TYPE_CHECKING:
    from aurv_drake.fast.compiled import CompiledLoop

__all__ = ["NUMPY_EVALUATED", "kernel_evaluated", "saturation_values", "KernelPlan", "kernel_plan", "cache_directory", "kernel_name", "is_cached", "Kernel",
           "worth_compiling", "JitLoop", "jit_loop", "compiled_functions", "HELPERS", "jit_forced"]

#: Measured on the study's loops (2-core machine): numpy costs about 0.4 µs per operation and call plus
#: 1.5 ns per operation and draw; numba compiles a loop in about 1 s plus 5 ms per operation, the vector
#: stages (:mod:`aurv_drake.fast.vector_kernels`) in about 0.05 s plus 0.65 ms (state feedback, 120
#: operations: 0.11 s; ANFSMC, 985: 0.64-0.70 s).
_NUMPY_CALL_S, _NUMPY_DRAW_S = 0.4e-6, 1.5e-9
_COMPILE_FIXED_S, _COMPILE_PER_OPERATION_S = 1.0, 5e-3
_VECTOR_COMPILE_FIXED_S, _VECTOR_COMPILE_PER_OPERATION_S = 0.05, 0.65e-3
_SIGNATURE = "void(float64, float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1])"


#: Functions the kernels leave to numpy: numpy's own (SIMD) implementations of these may differ from
#: the C library's in the last bit, so they are applied by numpy, on whole rows, between kernel stages.
#: Arithmetic, abs, sqrt, floor, ceil, min and max are exact, so the kernels evaluate them.
NUMPY_EVALUATED = frozenset({"np.sin", "np.cos", "np.tan", "np.arcsin", "np.arccos", "np.arctan", "np.tanh",
                             "np.exp", "np.log", "np.sinh", "np.cosh", "np.arctan2", "np.power"})
#: The scalar helpers of the kernels (:class:`aurv_drake.fast.compiled._Emitter`, ``scalar=True``): calls,
#: not branches, in the kernels (numba's compile time grows fast with the branches of one function).
#: ``_min``/``_max`` follow numpy: the first argument if it is NaN or strictly wins, else the second.
HELPERS = """
_jit = numba.njit(cache=True, inline="never", error_model="numpy")


@_jit
def _where(c, a, b):
    return a if c else b


@_jit
def _min(a, b):
    return a if a < b or a != a else b


@_jit
def _max(a, b):
    return a if a > b or a != a else b


@_jit
def _and(a, b):
    return a and b


@_jit
def _or(a, b):
    return a or b


@_jit
def _not(a):
    return not a
"""
_CALL = re.compile(r"^(np\.\w+)\((.*)\)$")
_NAME = re.compile(r"\be\d+\b")

@dataclass(frozen=True)
class KernelPlan:
    """A loop's expressions as kernel stages and numpy steps (:func:`kernel_plan`).

    Attributes
    ----------
    source : Python source defining ``stage_0`` ... ``stage_<K>``, each
        ``(t, x, p, s, out)`` over the draws; ``s`` is the scratch array
        (one row per value passed between stages).
    stages : K + 1.
    steps : per stage k >= 1, the numpy calls before it:
        ``(function name, argument row slices, result row slice)``.
    rows : rows of ``s``.
    operations : distinct sub-expressions (numpy operations of the numpy path).
    outputs : rows of ``out``.
    """

    source: str
    stages: int
    steps: tuple
    rows: int
    operations: int
    outputs: int


def kernel_plan(expressions: Sequence, arguments: Mapping[str, Sequence],
                in_kernel: frozenset[str] | None = None) -> KernelPlan:
    """The kernel stages of ``expressions`` (module docstring).

    ``arguments`` as in :func:`aurv_drake.fast.compiled.numpy_function` (``"t"``:
    one variable, ``"x"``: the state, ``"p"``: the varied parameters, if any).
    ``x`` is ``(n, batch)``; ``p`` is ``(m, batch)`` or ``(m, 1)`` (one value
    for every draw); ``out`` is ``(len(expressions), batch)``.

    Every sub-expression gets a level: the largest level of its operands,
    plus one if it is a :data:`NUMPY_EVALUATED` call not in ``in_kernel``
    (default :func:`kernel_evaluated`).  Stage k computes the other
    sub-expressions of level k; before it, numpy applies the level-k calls to
    their arguments, gathered in blocks of rows of ``s``.  A call the kernel
    evaluates itself whose argument has :func:`saturation_values` looks those
    up first (numpy's values of them, computed here).
    """
    from aurv_drake.fast.compiled import _Emitter, check_distinct_names

    check_distinct_names(v for group in arguments.values() for v in group)
    indent = " " * 8
    variables, loads = {}, []
    for name, group in arguments.items():
        group = list(group)
        if name == "t":
            (variable,) = group
            variables[variable.get_id()] = "t"
            continue
        column = "jp" if name == "p" else "j"
        for i, variable in enumerate(group):
            variables[variable.get_id()] = f"{name}_{i}"
            loads.append(f"{indent}{name}_{i} = {name}[{i}, {column}]")
    emitter = _Emitter(variables, scalar=True, indent=indent)
    results = [emitter.emit(e) for e in expressions]
    lines = [line.strip().split(" = ", 1) for line in emitter.lines]
    in_kernel = kernel_evaluated() if in_kernel is None else frozenset(in_kernel)
    lines, helpers = look_up_saturation(lines, in_kernel)

    level: dict[str, int] = {}
    calls: dict[str, tuple[str, list[str]]] = {}      # name -> (numpy function, argument tokens)
    for name, code in lines:
        operands = _NAME.findall(code)
        value = max((level[o] for o in operands), default=0)
        match = _CALL.match(code)
        if match and match.group(1) in NUMPY_EVALUATED and match.group(1) not in in_kernel:
            calls[name] = (match.group(1), match.group(2).split(", "))
            value += 1
        level[name] = value
    stages = max(level.values(), default=0) + 1

    def level_of(token: str) -> int:
        return level.get(token, 0)

    # Rows of s: per level and function, the argument blocks then the result block.
    rows, steps, row_of, argument_rows = 0, [[] for _ in range(stages)], {}, []
    for k in range(1, stages):
        by_function: dict[str, list[str]] = {}
        for name, (function, _) in calls.items():
            if level[name] == k:
                by_function.setdefault(function, []).append(name)
        for function, names in by_function.items():
            count, blocks = len(names), []
            for position in range(len(calls[names[0]][1])):
                blocks.append(slice(rows, rows + count))
                for offset, name in enumerate(names):
                    argument_rows.append((rows + offset, calls[name][1][position]))
                rows += count
            for offset, name in enumerate(names):
                row_of[name] = rows + offset
            steps[k].append((function, tuple(blocks), slice(rows, rows + count)))
            rows += count
    # Values computed by a kernel stage and used by a later one.
    stage_of = {name: level[name] for name, _ in lines if name not in calls}
    uses: dict[int, set[str]] = {k: set() for k in range(stages)}
    for name, code in lines:
        if name not in calls:
            uses[level[name]].update(_NAME.findall(code))
    for row, token in argument_rows:
        uses[level_of(token)].update(_NAME.findall(token))
    uses[stages - 1].update(n for r in results for n in _NAME.findall(r))
    for k, names in uses.items():
        for name in sorted(names):
            if name in stage_of and stage_of[name] < k and name not in row_of:
                row_of[name] = rows
                rows += 1

    source = ["import numba", "import numpy as np", "", HELPERS + "".join(helpers)]
    for k in range(stages):
        body = [f"{indent}{name} = s[{row_of[name]}, j]" for name in sorted(uses[k], key=lambda n: int(n[1:]))
                if (name in calls and level[name] <= k) or (name in stage_of and stage_of[name] < k)]
        body += [f"{indent}{name} = {code}" for name, code in lines if name not in calls and level[name] == k]
        body += [f"{indent}s[{row}, j] = {token}" for row, token in argument_rows if level_of(token) == k]
        body += [f"{indent}s[{row_of[name]}, j] = {name}" for name, stage in stage_of.items()
                 if stage == k and name in row_of]
        if k == stages - 1:
            body += [f"{indent}out[{i}, j] = {r}" for i, r in enumerate(results)]
        source += ["", f"def stage_{k}(t, x, p, s, out):", "    wide = p.shape[1] > 1",
                   "    for j in range(out.shape[1]):", "        jp = j if wide else 0"] + loads + body
    return KernelPlan(source="\n".join(source) + "\n", stages=stages, steps=tuple(tuple(s) for s in steps),
                      rows=rows, operations=len(lines), outputs=len(results))


@lru_cache(maxsize=1)
def _numba_version() -> str:
    from importlib.metadata import version

    return version("numba")


def cache_directory() -> Path | None:
    """Where compiled kernels are kept: ``$AURV_DRAKE_CACHE`` or ``~/.cache/aurv_drake``, per numba and
    Python version; None if it cannot be written (kernels are then compiled in memory only)."""
    root = os.environ.get("AURV_DRAKE_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "aurv_drake")
    path = Path(root) / f"kernels-numba{_numba_version()}-py{sys.version_info[0]}{sys.version_info[1]}"
    try:
        path.mkdir(parents=True, exist_ok=True)
        if not os.access(path, os.W_OK):
            return None
    except OSError:
        return None
    return path


#: Part of a kernel's name: a new value retires the kernels cached by an older generator.
_FORMAT = "staged-2"


def kernel_name(numpy_source: str) -> str:
    """The name of the kernel of a numpy function (:func:`aurv_drake.fast.compiled.numpy_function`'s
    ``.source``; :func:`jit_loop`): equal sources, equal expressions and equal
    :func:`kernel_evaluated` functions, one kernel.  A :class:`Kernel` built
    without a name is named after its own source the same way."""
    key = _FORMAT + ",".join(sorted(kernel_evaluated())) + "\n" + numpy_source
    return "aurv_kernel_" + hashlib.sha256(key.encode()).hexdigest()[:24]


def is_cached(name: str) -> bool:
    """True if every stage of kernel ``name`` is compiled in the disk cache (a marker written after them)."""
    directory = cache_directory()
    return directory is not None and (directory / f"{name}.ready").exists()


@lru_cache(maxsize=512)
def compiled_functions(name: str, source: str, functions: tuple[str, ...], signature) -> tuple:
    """The numba-compiled ``functions`` of the generated module ``source``, from the disk cache if there.

    ``signature`` is numba's, as a string or as types (e.g. with a ``types.FunctionType`` argument).

    The source is written once to :func:`cache_directory` (atomically) and
    imported from there as module ``name``, so numba caches the machine code
    beside it; a ``.ready`` marker is written after every function compiled
    (:func:`is_cached`).  Without a writable cache they are compiled in memory.
    """
    import numba

    directory = cache_directory()
    options = dict(error_model="numpy", nogil=True, boundscheck=False)
    if directory is None:
        namespace: dict = {}
        in_memory = source.replace("numba.njit(cache=True", "numba.njit(cache=False")   # the helpers too
        exec(compile(in_memory, f"<{name}>", "exec"), namespace)  # noqa: S102 (generated from expressions)
        return tuple(numba.njit(signature, cache=False, **options)(namespace[f]) for f in functions)
    path = directory / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        with tempfile.NamedTemporaryFile("w", dir=directory, suffix=".tmp", delete=False) as handle:
            handle.write(source)
        os.replace(handle.name, path)
    module = sys.modules.get(name)
    if module is None:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module      # numba's cache finds the module by name when it loads
        spec.loader.exec_module(module)
    namespace = vars(module)
    compiled = tuple(numba.njit(signature, cache=True, **options)(namespace[f]) for f in functions)
    (directory / f"{name}.ready").touch()
    return compiled


class Kernel:
    """``kernel(t, x, p, out)``: the plan's stages and numpy steps over a batch (module docstring).

    The stages are SIMD code (:mod:`aurv_drake.fast.vector_kernels`) if ``vector``
    (default: unless ``AURV_DRAKE_VECTOR=0``) and the plan is in its subset,
    else numba loops; the numbers are the same.  ``x``, ``p`` and ``out`` are
    C-contiguous float64; ``p`` may have one column for every draw.
    """

    def __init__(self, plan: KernelPlan, name: str | None = None, vector: bool | None = None):
        from aurv_drake.fast.vector_kernels import vector_enabled, vector_stages

        self.plan = plan
        name = name or kernel_name(plan.source)
        self.vector = vector_enabled() if vector is None else bool(vector)
        directory = cache_directory()
        if self.vector:
            try:
                self._stages = vector_stages(name, plan.source, plan.stages, directory)
                if directory is not None:
                    (directory / f"{name}.ready").touch()
            except NotImplementedError:
                self.vector = False
        if not self.vector:
            self._stages = compiled_functions(name, plan.source, tuple(f"stage_{k}" for k in range(plan.stages)),
                                              _SIGNATURE)
        self._steps = [[(getattr(np, function.removeprefix("np.")), arguments, result)
                        for function, arguments, result in steps] for steps in plan.steps]
        self._local = threading.local()

    def _scratch(self, n: int):
        """This thread's scratch array ``s`` for ``n`` draws, with the numpy steps' views of it."""
        local = self._local
        if getattr(local, "n", None) != n:
            s = np.empty((self.plan.rows, n))
            local.n, local.s, local.address = n, s, s.ctypes.data
            local.steps = [[(function, tuple(s[block] for block in arguments), s[result])
                            for function, arguments, result in steps] for steps in self._steps]
            local.parameters = local.parameters_address = None
        return local

    def __call__(self, t: float, x: np.ndarray, p: np.ndarray, out: np.ndarray) -> np.ndarray:
        n = x.shape[1]
        scratch = self._scratch(n)
        if self.vector:
            if p.shape[1] != n:
                p = np.ascontiguousarray(np.broadcast_to(p, (p.shape[0], n)))
            for name, array in (("x", x), ("p", p), ("out", out)):
                if array.dtype != np.float64 or not array.flags.c_contiguous or array.shape[1] != n:
                    raise ValueError(f"kernel: {name} must be C-contiguous float64 with {n} columns")
            if p is not scratch.parameters:      # the same parameter table on every call of a batch
                scratch.parameters, scratch.parameters_address = p, p.ctypes.data
            addresses = (x.ctypes.data, scratch.parameters_address, scratch.address, out.ctypes.data)
        for k, stage in enumerate(self._stages):
            for function, arguments, result in scratch.steps[k]:
                function(*arguments, out=result)
            if self.vector:
                stage(t, *addresses, n)
            else:
                stage(t, x, p, scratch.s, out)
        return out


def jit_forced() -> bool | None:
    """``AURV_DRAKE_JIT``: 0 (never compile) False, 1 (always) True, unset None; else ValueError."""
    forced = os.environ.get("AURV_DRAKE_JIT", "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    if forced:
        raise ValueError(f"AURV_DRAKE_JIT must be 0, 1 or unset, got {forced!r}")
    return None


def worth_compiling(operations: int, evaluations: int, batch: int, cached: bool = False) -> bool:
    """Whether compiling repays itself on ``evaluations`` calls over ``batch`` draws (module docstring);
    always True for a kernel already ``cached``; ``AURV_DRAKE_JIT`` = 0 / 1 forces the answer."""
    forced = jit_forced()
    if forced is not None:
        return forced
    if cached:
        return True
    from aurv_drake.fast.vector_kernels import vector_enabled

    numpy_s = evaluations * operations * (_NUMPY_CALL_S + _NUMPY_DRAW_S * batch)
    if vector_enabled():
        return numpy_s > _VECTOR_COMPILE_FIXED_S + _VECTOR_COMPILE_PER_OPERATION_S * operations
    return numpy_s > _COMPILE_FIXED_S + _COMPILE_PER_OPERATION_S * operations


class JitLoop:
    """:meth:`CompiledLoop.rhs` / :meth:`CompiledLoop.evaluate` for ``(n, batch)`` states and a scalar
    time, in one :class:`Kernel` (ẋ and the outputs of ``ports``; :meth:`rhs` drops the outputs, which
    costs a little per call and halves the compiling).  The numbers are the numpy path's, bit for bit."""

    def __init__(self, loop: "CompiledLoop", ports: Sequence[str], plan: KernelPlan, name: str | None = None):
        self.loop = loop
        self.ports = tuple(ports)
        self._kernel = Kernel(plan, name)

    def _parameters(self, p) -> np.ndarray:
        if not self.loop.parameter_variables:
            return np.zeros((0, 1))
        p = self.loop.parameter_defaults[:, None] if p is None else p
        return np.ascontiguousarray(p, dtype=float)

    def _run(self, t, x, p) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=float)
        return self._kernel(float(t), x, self._parameters(p), np.empty((self._kernel.plan.outputs, x.shape[1])))

    def rhs(self, t: float, x: np.ndarray, p=None) -> np.ndarray:
        return self._run(t, x, p)[:self.loop.num_states]

    def evaluate(self, t: float, x: np.ndarray, p=None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        out = self._run(t, x, p)
        n = self.loop.num_states
        return out[:n], self.loop._split(out, self.ports, n)


def jit_loop(loop: "CompiledLoop", ports: Sequence[str] = (), *, evaluations: int, batch: int) -> JitLoop | None:
    """A :class:`JitLoop` of ``loop`` if compiling repays itself on ``evaluations`` calls over ``batch``
    draws, or the kernel is cached (:func:`worth_compiling`); else None (stay on numpy).

    The kernel is named after the numpy function of the same outputs (which the numpy path
    generates anyway), so deciding costs no code generation."""
    if jit_forced() is False:           # AURV_DRAKE_JIT=0: not even the name (it loads numba)
        return None
    ports = tuple(ports)
    flat = list(loop.dynamics) + [e for port in ports for e in loop.output_expressions[port]]
    numpy_version = loop._function(("evaluate", ports), flat)
    name = kernel_name(numpy_version.source)
    if not worth_compiling(numpy_version.operations, evaluations, batch, is_cached(name)):
        return None
    key = ("kernel-plan", ports)
    plan = loop._cache.get(key)
    if plan is None:
        plan = loop._cache[key] = kernel_plan(flat, loop._arguments())
    return JitLoop(loop, ports, plan, name)
