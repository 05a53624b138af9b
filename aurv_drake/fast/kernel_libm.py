"""Which transcendental functions a batch kernel evaluates itself, and the lookups of saturated arguments.

Part of :mod:`aurv_drake.fast.kernels` (re-exported there; its docstring tells the
whole story).  numpy applies its own SIMD functions between kernel stages; a
function whose numpy values are the C library's (:func:`kernel_evaluated`)
the kernel calls itself, and where its argument is a clamp, the values at
the clamp's bounds (:func:`saturation_values`) come from a table of numpy's
values instead (:func:`look_up_saturation`).
"""

from __future__ import annotations

import ast
import hashlib
import math
import operator
import os
import re
from functools import lru_cache
from typing import Sequence

import numpy as np

__all__ = ["kernel_evaluated", "saturation_values", "look_up_saturation"]

_CALL = re.compile(r"^(np\.\w+)\((.*)\)$")

#: The unary functions of ``kernels.NUMPY_EVALUATED`` a kernel may evaluate itself (:func:`kernel_evaluated`).
_UNARY = ("np.sin", "np.cos", "np.tan", "np.arcsin", "np.arccos", "np.arctan", "np.tanh", "np.exp", "np.log",
          "np.sinh", "np.cosh")
#: The kernels' own evaluation of :data:`_UNARY` (numba's scalar functions: the C library's), row k = _UNARY[k].
_UNARY_TABLE_SOURCE = "import numpy as np\n\n\ndef unary_table(x, out):\n    for i in range(x.shape[0]):\n" \
    "        v = x[i]\n" + "".join(f"        out[{k}, i] = {f}(v)\n" for k, f in enumerate(_UNARY))
#: Saturation values kept per call (:func:`saturation_values`); a clamp has two.
_MAX_SATURATION_VALUES = 4


def _unary_sample() -> np.ndarray:
    """The values :func:`kernel_evaluated` compares on: 2^17 random ones over every scale, and the special ones."""
    rng = np.random.default_rng(20230277)
    n = 1 << 15
    magnitudes = 10.0 ** rng.uniform(-300.0, 300.0, n) * rng.choice([-1.0, 1.0], n)
    specials = [0.0, -0.0, np.inf, -np.inf, np.nan, np.pi, -np.pi, np.pi / 2, 1.0, -1.0, 710.0, -745.0]
    return np.concatenate([rng.uniform(-1.0, 1.0, n), rng.uniform(-np.pi, np.pi, n), rng.uniform(-50.0, 50.0, n),
                           magnitudes, specials])


@lru_cache(maxsize=1)
def kernel_evaluated() -> frozenset[str]:
    """The functions of :data:`aurv_drake.fast.kernels.NUMPY_EVALUATED` that the kernels evaluate themselves here.

    A unary function qualifies if numpy's value equals the kernel's (numba's
    scalar function, which is the C library's) on every value of
    :func:`_unary_sample` (131,084 values, uniform and log-uniform over every
    scale, ±0, ±inf, NaN; a NaN equals any NaN).  numpy's float64 ``cos`` and
    ``sin`` call the C library, its SIMD ``tanh``, ``arctan`` and ``exp``
    differ from it in 0.1-25 % of the values, so on the study's machine this
    is ``{"np.cos", "np.sin"}``.  The set is part of each kernel's name
    (:func:`aurv_drake.fast.kernels.kernel_name`).  ``AURV_DRAKE_JIT_LIBM=0`` makes it empty.
    """
    if os.environ.get("AURV_DRAKE_JIT_LIBM", "").strip() == "0":
        return frozenset()
    name = "aurv_unary_" + hashlib.sha256(_UNARY_TABLE_SOURCE.encode()).hexdigest()[:24]
    from aurv_drake.fast.kernels import compiled_functions

    (table,) = compiled_functions(name, _UNARY_TABLE_SOURCE, ("unary_table",), "void(float64[::1], float64[:, ::1])")
    x = _unary_sample()
    kernel = np.empty((len(_UNARY), x.size))
    with np.errstate(all="ignore"):
        table(x, kernel)
        agree = []
        for row, function in enumerate(_UNARY):
            reference = getattr(np, function.removeprefix("np."))(x)
            nan = np.isnan(reference)
            if np.array_equal(nan, np.isnan(kernel[row])) and \
                    np.where(nan, 0.0, reference).tobytes() == np.where(nan, 0.0, kernel[row]).tobytes():
                agree.append(function)
    return frozenset(agree)


_OPERATORS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def saturation_values(lines: Sequence[tuple[str, str]]) -> dict[str, tuple[float, ...]]:
    """Per kernel line ``(name, code)``: values the sub-expression takes exactly wherever a clamp saturates.

    ``min(a, b)`` and ``max(a, b)`` (and ``where(c, a, b)``) take the values of
    either operand, so a literal bound is one; arithmetic with literals maps
    them (``π · min(max(u, -1), 1)``: ``{-π, π}``).  Only finite nonzero values
    are kept (a table lookup compares with ``==``, which does not tell ±0
    apart), at most :data:`_MAX_SATURATION_VALUES` per line.  The values are a
    guess of which arguments repeat: a wrong guess costs one comparison, never
    a bit, because a hit returns numpy's value of that very number.
    """
    found: dict[str, frozenset] = {}

    def values(node) -> frozenset:
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            return frozenset({float(node.value)})
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return frozenset(-v for v in values(node.operand))
        if isinstance(node, ast.Name):
            return found.get(node.id, frozenset())
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            left, right = values(node.left), values(node.right)
            if not left or not right or len(left) * len(right) > _MAX_SATURATION_VALUES:
                return frozenset()
            apply = _OPERATORS[type(node.op)]
            try:
                return frozenset(apply(a, b) for a in left for b in right)
            except (ZeroDivisionError, OverflowError):
                return frozenset()
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("_min", "_max", "_where"):
            operands = node.args[1:] if node.func.id == "_where" else node.args
            union = frozenset().union(*(values(a) for a in operands))
            return union if len(union) <= _MAX_SATURATION_VALUES else frozenset()
        return frozenset()

    for name, code in lines:
        v = values(ast.parse(code, mode="eval").body)
        if v:
            found[name] = v
    return {name: tuple(sorted(x for x in v if math.isfinite(x) and x != 0.0)) for name, v in found.items()}


def _table_helper(function: str, count: int) -> str:
    """Source of ``_at_<f>_<count>(a, v0, r0, ...)``: ``r_i`` if ``a == v_i``, else ``f(a)``."""
    arguments = ", ".join(f"v{i}, r{i}" for i in range(count))
    tests = "".join(f"    if a == v{i}:\n        return r{i}\n" for i in range(count))
    return f"\n\n@_jit\ndef _at_{function[3:]}_{count}(a, {arguments}):\n{tests}    return {function}(a)\n"


def look_up_saturation(lines: list, in_kernel: frozenset[str]) -> tuple[list, list[str]]:
    """``lines`` with each in-kernel call of an argument with :func:`saturation_values` as a table
    lookup (``_at_cos_2(e, -π, cos(-π), π, cos(π))``, numpy's values), and the helpers' sources."""
    saturated = saturation_values(lines)
    helpers: dict[tuple[str, int], str] = {}
    rewritten = []
    for name, code in lines:
        match = _CALL.match(code)
        if match and match.group(1) in in_kernel and match.group(2) in saturated and saturated[match.group(2)]:
            function, points = match.group(1), saturated[match.group(2)]
            with np.errstate(all="ignore"):
                results = getattr(np, function.removeprefix("np."))(np.array(points))
            pairs = [(v, float(r)) for v, r in zip(points, results) if np.isfinite(r)]
            if pairs:
                key = (function, len(pairs))
                helpers.setdefault(key, _table_helper(*key))
                table = ", ".join(f"{v!r}, {r!r}" for v, r in pairs)
                code = f"_at_{function[3:]}_{len(pairs)}({match.group(2)}, {table})"
        rewritten.append([name, code])
    return rewritten, [helpers[key] for key in sorted(helpers)]
