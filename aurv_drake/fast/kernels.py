"""Machine code from the loop's generated code: the one numba cache, and batch kernels over the draws.

Two kinds of compiled functions, both through :func:`compiled_functions`:

* the scalar kernel of a loop's ẋ (:func:`aurv_drake.fast.compiled.scalar_kernel`) and the mission
  integrator (:mod:`aurv_drake.fast.missions`), for single missions;
* batch kernels (:func:`jit_loop`): :class:`~aurv_drake.fast.compiled.CompiledLoop`
  evaluates its expressions with numpy on ``(n, batch)`` arrays, one numpy
  operation per distinct sub-expression on the whole batch: for a large loop
  on a modest batch mostly numpy's per-operation overhead (the Fig. 9 ANFSMC
  loop: about 1,000 operations).  A :class:`Kernel` computes the *same*
  expressions, emitted by the same walk, as loops over the draws::

      for j in range(batch):
          x_0 = x[0, j]; ...          # the draw's state and parameters
          e0 = ...; e1 = ...          # every sub-expression once, in numpy's order
          out[i, j] = ...

The kernels do the arithmetic (the same IEEE operations in the same order, and ``abs``, ``sqrt``,
``floor``, ``ceil``, ``min``, ``max`` with numpy's rules for NaN and signed zeros); numpy's own
transcendental functions (its SIMD ``exp``, ``tanh``, ``arctan`` ... may differ from the C library's
in the last bit) are left to numpy: a sub-expression's level is the number of such calls it depends
on in a chain, kernel stage k computes level k, and between stages numpy applies the calls to whole
rows (:func:`kernel_plan`).  So a batch kernel gives the numpy path's results bit for bit
(``tests/test_kernels.py``): whether a batch is compiled (the caller's choice, ``compiled=`` of
:func:`aurv_drake.fast.integration.integrate_fixed_step`) changes its speed, never a number.

The cache (:func:`cache_directory`) heals: every generated module is written atomically (temp file,
fsync, rename) and compared with the source it must hold before use; numba's cache files of it are
used only if their SHA-256 matches the digest recorded after they were written.  On any mismatch or
load error the entry is deleted and compiled again, with one warning line naming the cache folder.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import sys
import tempfile
import threading
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from aurv_drake.fast.compiled import KERNEL_IMPORTS, Emitter, check_distinct_names

if TYPE_CHECKING:
    from aurv_drake.fast.compiled import CompiledLoop

__all__ = ["NUMPY_EVALUATED", "KernelPlan", "kernel_plan", "cache_directory", "kernel_name", "Kernel",
           "JitLoop", "jit_loop", "compiled_functions", "KernelCacheWarning"]

_SIGNATURE = "void(float64, float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1])"

#: Functions the kernels leave to numpy: numpy's own (SIMD) implementations of these may differ from
#: the C library's in the last bit, so they are applied by numpy, on whole rows, between kernel stages.
#: Arithmetic, abs, sqrt, floor, ceil, min and max are exact, so the kernels evaluate them.
NUMPY_EVALUATED = frozenset({"np.sin", "np.cos", "np.tan", "np.arcsin", "np.arccos", "np.arctan", "np.tanh",
                             "np.exp", "np.log", "np.sinh", "np.cosh", "np.arctan2", "np.power"})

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


def kernel_plan(expressions: Sequence, arguments: Mapping[str, Sequence]) -> KernelPlan:
    """The kernel stages of ``expressions`` (module docstring).

    ``arguments`` as in :func:`aurv_drake.fast.compiled.numpy_function` (``"t"``:
    one variable, ``"x"``: the state, ``"p"``: the varied parameters, if any).
    ``x`` is ``(n, batch)``; ``p`` is ``(m, batch)`` or ``(m, 1)`` (one value
    for every draw); ``out`` is ``(len(expressions), batch)``.

    Every sub-expression gets a level: the largest level of its operands,
    plus one if it is a :data:`NUMPY_EVALUATED` call.  Stage k computes the
    other sub-expressions of level k; before it, numpy applies the level-k
    calls to their arguments, gathered in blocks of rows of ``s``.
    """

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
    emitter = Emitter(variables, scalar=True, indent=indent)
    results = [emitter.emit(e) for e in expressions]
    lines = [line.strip().split(" = ", 1) for line in emitter.lines]

    level: dict[str, int] = {}
    calls: dict[str, tuple[str, list[str]]] = {}      # name -> (numpy function, argument tokens)
    for name, code in lines:
        operands = _NAME.findall(code)
        value = max((level[o] for o in operands), default=0)
        match = _CALL.match(code)
        if match and match.group(1) in NUMPY_EVALUATED:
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

    source = ["import numpy as np", "", KERNEL_IMPORTS, ""]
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


@lru_cache(maxsize=1)
def _helpers_version() -> str:
    """The digest of :mod:`aurv_drake.fast.kernel_helpers`: numba compiles the helpers into every kernel that
    calls them, and a kernel's name says only its own source, so other helpers need another cache."""
    from aurv_drake.fast import kernel_helpers

    return hashlib.sha256(Path(kernel_helpers.__file__).read_bytes()).hexdigest()[:12]


def cache_directory() -> Path | None:
    """Where compiled kernels are kept: ``$AURV_DRAKE_CACHE`` or ``~/.cache/aurv_drake``, per numba and
    Python version and version of the kernel helpers; None if it cannot be written (kernels are then
    compiled in memory only)."""
    root = os.environ.get("AURV_DRAKE_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "aurv_drake")
    path = Path(root) / (f"kernels-numba{_numba_version()}-py{sys.version_info[0]}{sys.version_info[1]}"
                         f"-helpers{_helpers_version()}")
    try:
        path.mkdir(parents=True, exist_ok=True)
        if not os.access(path, os.W_OK):
            return None
    except OSError:
        return None
    return path


#: Part of a batch kernel's name: a new value retires the kernels cached by an older generator.
_FORMAT = "staged-3"


def kernel_name(numpy_source: str) -> str:
    """The name of the batch kernel of a numpy function (:func:`aurv_drake.fast.compiled.numpy_function`'s
    ``.source``): equal sources, equal expressions, one kernel."""
    return "aurv_kernel_" + hashlib.sha256((_FORMAT + numpy_source).encode()).hexdigest()[:24]


class KernelCacheWarning(UserWarning):
    """A kernel cache entry was unreadable or did not match its digest; it was deleted and compiled again."""


def _write_atomically(path: Path, data: bytes) -> None:
    with tempfile.NamedTemporaryFile("wb", dir=path.parent, prefix=f".{path.name}.", suffix=".tmp",
                                     delete=False) as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(handle.name, path)


def _numba_files(directory: Path, name: str) -> list[Path]:
    """numba's cache files of module ``name`` (numba keeps them in ``__pycache__`` beside the module)."""
    return sorted((directory / "__pycache__").glob(f"{name}.*.nb[ic]"))


def _digest(files: Sequence[Path]) -> str:
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _discard(directory: Path, name: str, reason: str) -> None:
    """Delete the cache entry ``name`` (its numba files, digest and module) and say so in one line."""
    for path in [*_numba_files(directory, name), directory / f"{name}.sha256"]:
        path.unlink(missing_ok=True)
    sys.modules.pop(name, None)
    # Reported at the entry's module, line 0: one line on stderr (warnings.warn would print the source line
    # of the caller under it).
    warnings.warn_explicit(f"aurv_drake: kernel cache entry {name} in {directory} {reason}; deleted, compiling "
                           "it again", KernelCacheWarning, str(directory / f"{name}.py"), 0)


def _verified_module(directory: Path, name: str, source: str):
    """The module ``name`` of ``source`` from the cache, its file and numba's files verified first."""
    path, digest = directory / f"{name}.py", directory / f"{name}.sha256"
    try:
        current = path.read_bytes().decode()
    except FileNotFoundError:
        current = None              # a new entry
    except (OSError, UnicodeDecodeError) as error:
        current = error             # a damaged one
    if current != source:
        if isinstance(current, Exception):
            _discard(directory, name, f"could not be read ({type(current).__name__})")
        elif current is not None:
            _discard(directory, name, "held other source than its name says")
        else:
            for stale in [*_numba_files(directory, name), digest]:
                stale.unlink(missing_ok=True)
        _write_atomically(path, source.encode())
    files = _numba_files(directory, name)
    if files:
        try:
            recorded = digest.read_text().strip()
        except (OSError, ValueError):       # missing, unreadable or not text (UnicodeDecodeError)
            recorded = None
        if recorded != _digest(files):
            _discard(directory, name, "had numba files that do not match their recorded digest")
    module = sys.modules.get(name)
    if module is None:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module      # numba's cache finds the module by name when it loads
        spec.loader.exec_module(module)
    return module


@lru_cache(maxsize=512)
def compiled_functions(name: str, source: str, functions: tuple[str, ...], signature) -> tuple:
    """The numba-compiled ``functions`` of the module ``source``, from the disk cache if it is there.

    ``signature`` is numba's, as a string or as types (e.g. with a ``types.FunctionType`` argument).
    The module is kept in :func:`cache_directory` as ``name.py``, numba's machine code beside it, both
    verified before use (module docstring); without a writable cache it is compiled in memory.
    """
    import numba

    directory = cache_directory()
    options = dict(error_model="numpy", nogil=True, boundscheck=False)
    if directory is None:
        namespace: dict = {"__name__": name}
        exec(compile(source, f"<{name}>", "exec"), namespace)  # noqa: S102 (generated from expressions)
        return tuple(numba.njit(signature, cache=False, **options)(namespace[f]) for f in functions)
    with _entry_lock(directory, name):
        for attempt in (1, 2):
            module = _verified_module(directory, name, source)
            try:
                compiled = tuple(numba.njit(signature, cache=True, **options)(getattr(module, f)) for f in functions)
                break
            except Exception as error:      # numba's loader: EOFError, UnpicklingError, ... on a corrupt entry
                if attempt == 2:
                    raise
                _discard(directory, name, f"could not be loaded ({type(error).__name__}: {error})")
        _write_atomically(directory / f"{name}.sha256", _digest(_numba_files(directory, name)).encode())
    return compiled


@contextmanager
def _entry_lock(directory: Path, name: str):
    """Hold the cache entry ``name`` alone: processes that compile the same kernel at once (the workers of
    a first run on an empty cache) take turns, so none reads another's numba files before their digest
    is written.  An advisory ``fcntl.flock`` on ``name.lock``; without ``fcntl`` (not POSIX), no lock."""
    try:
        import fcntl
    except ImportError:     # pragma: no cover - POSIX only
        yield
        return
    with open(directory / f"{name}.lock", "a") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


class Kernel:
    """``kernel(t, x, p, out)``: the plan's numba stages and numpy steps over a batch (module docstring).

    ``x``, ``p`` and ``out`` are C-contiguous float64; ``p`` may have one column for every draw.
    """

    def __init__(self, plan: KernelPlan, name: str | None = None):
        self.plan = plan
        name = name or kernel_name(plan.source)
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
            local.n, local.s = n, s
            local.steps = [[(function, tuple(s[block] for block in arguments), s[result])
                            for function, arguments, result in steps] for steps in self._steps]
        return local

    def __call__(self, t: float, x: np.ndarray, p: np.ndarray, out: np.ndarray) -> np.ndarray:
        scratch = self._scratch(x.shape[1])
        for k, stage in enumerate(self._stages):
            for function, arguments, result in scratch.steps[k]:
                function(*arguments, out=result)
            stage(t, x, p, scratch.s, out)
        return out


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
        return out[:n], self.loop.split(out, self.ports, n)


def jit_loop(loop: "CompiledLoop", ports: Sequence[str] = ()) -> JitLoop:
    """The :class:`JitLoop` of ``loop`` with the outputs of ``ports`` (compiled, or loaded from the cache)."""
    ports = tuple(ports)
    flat = list(loop.dynamics) + [e for port in ports for e in loop.output_expressions[port]]
    key = ("kernel", ports)
    jit = loop.memo.get(key)
    if jit is None:
        numpy_version = loop.function(("evaluate", ports), flat)
        jit = loop.memo[key] = JitLoop(loop, ports, kernel_plan(flat, loop.arguments()),
                                         kernel_name(numpy_version.source))
    return jit
