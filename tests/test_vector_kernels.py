"""The SIMD stages (aurv_drake.fast.vector_kernels) give the numba stages' and the numpy path's numbers bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.symbolic import Variable, abs as sym_abs, ceil, cos, floor, if_then_else, logical_and, logical_not, \
    logical_or, max as sym_max, min as sym_min, sin, sqrt, tanh

from aurv_drake.fast import vector_kernels
from aurv_drake.fast.compiled import numpy_function
from aurv_drake.fast.kernels import Kernel, kernel_plan

pytestmark = pytest.mark.xdist_group("kernels")


def _same(a: np.ndarray, b: np.ndarray, what) -> None:
    """Bit for bit; a NaN is any NaN (IEEE leaves a NaN result's sign open)."""
    assert np.array_equal(np.isnan(a), np.isnan(b)), what
    assert np.where(np.isnan(a), 0.0, a).tobytes() == np.where(np.isnan(b), 0.0, b).tobytes(), what


def _expressions():
    t, a, b, k = Variable("t"), Variable("a"), Variable("b"), Variable("k")
    clamp = sym_min(sym_max(a, -1.0), 1.0)
    expressions = [
        a + b * t, a * b - 2.5, a / b, -a, sym_min(a, b), sym_max(a, b), sym_min(b, a), sym_max(b, a),
        if_then_else(a > b, a, b), if_then_else(a <= b, 1.0, -1.0), if_then_else(a == b, a, 0.0),
        if_then_else(a != b, a, 0.0), if_then_else(logical_and(a > 0, b < 0), a, b),
        if_then_else(logical_or(a > 1, b > 1), 2.0, 3.0), if_then_else(logical_not(a >= b), a - b, b - a),
        sym_abs(a), sqrt(sym_abs(b) + 0.1), floor(a), ceil(b), cos(a), sin(b), cos(np.pi * clamp), cos(0.5 + clamp),
        tanh(a) * k, cos(tanh(b) + sin(a)) + k * t,
    ]
    return expressions, {"t": [t], "x": [a, b], "p": [k]}


def _columns(batch: int, seed: int = 0) -> np.ndarray:
    """Random values, the clamp's bounds, NaN, ±0, ±inf, and ties (first columns, when there is room)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-3.0, 3.0, (2, batch))
    specials = [np.nan, 0.0, -0.0, np.inf, -np.inf, 1.0, -1.0, 1.5]
    for column, value in enumerate(specials[:batch]):
        x[0, column] = value
        x[1, (column + 3) % batch] = value
    x[:, -1] = x[0, -1]
    return x


@pytest.mark.parametrize("batch", [97, 3, 4, 1])
def test_vector_stages_give_the_numba_stages_and_numpys_bits(batch):
    """Every construct the vector stages translate, in the 4-lane loop and in the tail, on awkward values."""
    expressions, arguments = _expressions()
    x = _columns(batch)
    p = np.linspace(-2.0, 2.0, batch)[None, :]
    rows = len(expressions)
    with np.errstate(all="ignore"):
        expected = numpy_function(expressions, arguments, into=True)(t=0.75, x=x, p=p, out=np.empty((rows, batch)))
        plan = kernel_plan(expressions, arguments)
        vector, scalar = Kernel(plan, vector=True), Kernel(plan, vector=False)
        assert vector.vector and not scalar.vector
        got = vector(0.75, x, p, np.empty((rows, batch)))
        reference = scalar(0.75, x, p, np.empty((rows, batch)))
        shared = vector(0.75, x, np.array([[0.5]]), np.empty((rows, batch)))    # one column for every draw
        wide = vector(0.75, x, np.full((1, batch), 0.5), np.empty((rows, batch)))
    for row in range(rows):
        _same(got[row], expected[row], (batch, row, str(expressions[row])))
        _same(got[row], reference[row], (batch, row, "numba"))
        _same(shared[row], wide[row], (batch, row, "shared p"))


def test_the_ir_keeps_every_operation_exact():
    """No fast-math flag, the C library's calls marked nobuiltin, lookups calling it only in missing lanes."""
    expressions, arguments = _expressions()
    plan = kernel_plan(expressions, arguments, in_kernel=frozenset({"np.cos", "np.sin"}))
    ir = vector_kernels.module_ir(plan.source, plan.stages)
    assert not any(flag in ir for flag in (" fast ", " contract ", " reassoc ", " nnan ", " ninf ", " afn "))
    assert "declare double @cos(double)" in ir and "call double @cos(double" in ir
    assert all(line.endswith("#0") for line in ir.splitlines() if "call double @" in line)
    assert "attributes #0 = { nobuiltin }" in ir
    assert "fcmp oeq <4 x double>" in ir and "phi <4 x double>" in ir          # the lookup's lanes


def test_a_statement_outside_the_subset_keeps_the_numba_stages(monkeypatch):
    source = "def stage_0(t, x, p, s, out):\n    for j in range(out.shape[1]):\n        e0 = x[0, j] ** 2\n" \
             "        out[0, j] = e0\n"
    with pytest.raises(NotImplementedError, match=r"x\[0, j\] \*\* 2"):
        vector_kernels.module_ir(source, 1)

    def unsupported(*args, **kwargs):
        raise NotImplementedError("vector kernels: test")

    expressions, arguments = _expressions()
    plan = kernel_plan(expressions, arguments)
    monkeypatch.setattr(vector_kernels, "vector_stages", unsupported)
    kernel = Kernel(plan)
    assert not kernel.vector
    x = _columns(9)
    with np.errstate(all="ignore"):
        expected = Kernel(plan, vector=False)(0.5, x, np.ones((1, 9)), np.empty((len(expressions), 9)))
        _same(kernel(0.5, x, np.ones((1, 9)), np.empty((len(expressions), 9))), expected, "fallback")


def test_the_switch_and_the_array_checks(monkeypatch):
    monkeypatch.setenv("AURV_DRAKE_VECTOR", "0")
    expressions, arguments = _expressions()
    plan = kernel_plan(expressions, arguments)
    assert not Kernel(plan).vector
    monkeypatch.setenv("AURV_DRAKE_VECTOR", "fast")
    with pytest.raises(ValueError, match="AURV_DRAKE_VECTOR must be 0, 1 or unset"):
        Kernel(plan)
    monkeypatch.delenv("AURV_DRAKE_VECTOR")
    kernel = Kernel(plan)
    assert kernel.vector
    x = _columns(8)
    with pytest.raises(ValueError, match="out must be C-contiguous float64 with 8 columns"):
        kernel(0.0, x, np.ones((1, 8)), np.empty((len(expressions), 16))[:, ::2])
    with pytest.raises(ValueError, match="x must be C-contiguous float64"):
        kernel(0.0, np.asfortranarray(x), np.ones((1, 8)), np.empty((len(expressions), 8)))


def test_threads_calling_one_kernel_do_not_share_its_scratch():
    """ctypes releases the GIL during a vector stage, so two threads run one kernel at once; each has
    its own scratch array (and a parameter table of its own), so each gets its own numbers."""
    from concurrent.futures import ThreadPoolExecutor

    expressions, arguments = _expressions()
    kernel = Kernel(kernel_plan(expressions, arguments), vector=True)
    rows = len(expressions)
    inputs = [(_columns(64, seed), np.full((1, 64), float(seed))) for seed in range(8)]
    with np.errstate(all="ignore"):
        expected = [kernel(0.5, x, p, np.empty((rows, 64))) for x, p in inputs]

        def run(index):
            x, p = inputs[index]
            return [kernel(0.5, x, p, np.empty((rows, 64))) for _ in range(30)]

        with ThreadPoolExecutor(4) as pool:
            results = list(pool.map(run, range(8)))
    for index, runs in enumerate(results):
        for got in runs:
            _same(got, expected[index], index)


def test_an_llvmlite_without_the_needed_api_keeps_the_numba_stages(monkeypatch):
    import llvmlite.binding as llvm

    expressions, arguments = _expressions()
    plan = kernel_plan(expressions + [sin(Variable("a")) * 3.25], arguments)     # a plan compiled nowhere yet
    vector_kernels._target.cache_clear()
    monkeypatch.setattr(llvm, "llvm_version_info", (14, 0, 1))        # typed pointers only
    try:
        with pytest.raises(NotImplementedError, match="vector kernels need llvmlite"):
            vector_kernels._target()
        assert not Kernel(plan).vector
    finally:
        monkeypatch.undo()
        vector_kernels._target.cache_clear()
    assert Kernel(plan).vector
