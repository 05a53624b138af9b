"""Kernel stages as explicit SIMD code: LLVM IR over 4-lane vectors, compiled by llvmlite.

The stages of :mod:`aurv_drake.fast.kernels` are scalar loops over the draws, and
numba does not vectorize them (each stage is one long loop body of about a
thousand operations, with helper calls).  :func:`vector_stages` translates the
*same* generated stage source, statement by statement, into LLVM IR in which
every value is a ``<4 x double>`` (four draws) and compiles it with llvmlite,
which numba already depends on::

    stage_k(t, x, p, s, out, n):   4 draws per iteration, then one at a time

The operations are the same IEEE operations in the same order: ``fadd``,
``fsub``, ``fmul``, ``fdiv`` without fast-math flags (so nothing is fused or
reassociated), ``llvm.sqrt``/``fabs``/``floor``/``ceil`` (exact), comparisons
as ordered (``!=`` unordered) ``fcmp``, ``_where`` as ``select``, ``_min`` and
``_max`` with numpy's NaN rule (``a`` if ``a < b`` or ``a`` is NaN, else
``b``), and the kernels' own C-library calls (:func:`aurv_drake.fast.kernels.
kernel_evaluated`) lane by lane, marked ``nobuiltin`` so LLVM cannot rewrite
them (``cos(-x)`` to ``cos(x)``); a table lookup of a saturated argument
calls the C library only in the lanes that miss.  So the results are the
numba stages' bit for bit (``tests/test_vector_kernels.py``), and through them
the numpy path's.

A statement outside this subset raises :class:`NotImplementedError`, and the
kernel keeps its numba stages.  The machine code is cached on disk beside the
numba kernels, per CPU.  ``AURV_DRAKE_VECTOR=0`` keeps the numba stages.
"""

from __future__ import annotations

import ast
import ctypes
import hashlib
import os
import struct
import tempfile
from functools import lru_cache
from pathlib import Path


__all__ = ["WIDTH", "stage_ir", "module_ir", "vector_stages", "vector_enabled"]

#: Draws per vector.  AVX2's four doubles; eight (AVX-512) measured no faster on the study's loops.
WIDTH = 4
_INTRINSICS = {"np.sqrt": "sqrt", "np.abs": "fabs", "np.floor": "floor", "np.ceil": "ceil"}
_LIBM = {"np.sin": "sin", "np.cos": "cos", "np.tan": "tan", "np.arcsin": "asin", "np.arccos": "acos",
         "np.arctan": "atan", "np.tanh": "tanh", "np.exp": "exp", "np.log": "log", "np.sinh": "sinh",
         "np.cosh": "cosh"}
_COMPARE = {ast.Lt: "olt", ast.LtE: "ole", ast.Gt: "ogt", ast.GtE: "oge", ast.Eq: "oeq", ast.NotEq: "une"}
_ARITHMETIC = {ast.Add: "fadd", ast.Sub: "fsub", ast.Mult: "fmul", ast.Div: "fdiv"}
_ARRAYS = ("x", "p", "s", "out")


def vector_enabled() -> bool:
    """``AURV_DRAKE_VECTOR``: unset or 1 compiles vector stages, 0 keeps numba's; else ValueError."""
    value = os.environ.get("AURV_DRAKE_VECTOR", "").strip()
    if value not in ("", "0", "1"):
        raise ValueError(f"AURV_DRAKE_VECTOR must be 0, 1 or unset, got {value!r}")
    return value != "0"


def _double(value: float) -> str:
    """An exact LLVM double literal (its IEEE bits in hex)."""
    return "0x%016X" % struct.unpack("<Q", struct.pack("<d", float(value)))[0]


class _Body:
    """The IR of one loop body of a stage at ``width`` lanes (a vector loop, or the scalar tail)."""

    def __init__(self, tag: str, width: int, index: str, start_block: str, helpers: dict[str, str]):
        self.tag, self.width, self.index = tag, width, index
        self.D, self.B = f"<{width} x double>", f"<{width} x i1>"
        self.lines: list[str] = []
        self.block = start_block
        self.values: dict[str, tuple[str, str]] = {}      # name -> (ssa, "d" | "b")
        self.helpers = helpers
        self.libm: set[str] = set()
        self.intrinsics: set[str] = set()
        self._count = 0

    def fresh(self, stem: str = "v") -> str:
        self._count += 1
        return f"%{self.tag}{stem}{self._count}"

    def constant(self, value: float) -> tuple[str, str]:
        literal = _double(value)
        return "<" + ", ".join([f"double {literal}"] * self.width) + ">", "d"

    def _address(self, array: str, row: int) -> str:
        offset, pointer = self.fresh("o"), self.fresh("a")
        self.lines.append(f"  {offset} = add i64 %row{row}, {self.index}")
        self.lines.append(f"  {pointer} = getelementptr double, ptr %{array}, i64 {offset}")
        return pointer

    def load(self, array: str, row: int) -> tuple[str, str]:
        value = self.fresh()
        self.lines.append(f"  {value} = load {self.D}, ptr {self._address(array, row)}, align 8")
        return value, "d"

    def store(self, array: str, row: int, value: tuple[str, str]) -> None:
        ssa = self.as_double(value)
        self.lines.append(f"  store {self.D} {ssa}, ptr {self._address(array, row)}, align 8")

    def as_double(self, value: tuple[str, str]) -> str:
        ssa, kind = value
        if kind == "d":
            return ssa
        converted = self.fresh()
        self.lines.append(f"  {converted} = uitofp {self.B} {ssa} to {self.D}")
        return converted

    def as_bool(self, value: tuple[str, str]) -> str:
        ssa, kind = value
        if kind == "b":
            return ssa
        truth = self.fresh()        # Python's truth of a float: nonzero, NaN included
        self.lines.append(f"  {truth} = fcmp une {self.D} {ssa}, {self.constant(0.0)[0]}")
        return truth

    def _double_operand(self, node) -> str:
        ssa, kind = self.expression(node)
        if kind != "d":
            raise NotImplementedError("vector kernels: a truth value used as a number")
        return ssa

    def _select(self, condition: str, a: str, b: str) -> str:
        value = self.fresh()
        self.lines.append(f"  {value} = select {self.B} {condition}, {self.D} {a}, {self.D} {b}")
        return value

    def _intrinsic(self, name: str, a: str) -> str:
        self.intrinsics.add(name)
        value = self.fresh()
        self.lines.append(f"  {value} = call {self.D} @llvm.{name}.v{self.width}f64({self.D} {a})")
        return value

    def _libm_lane(self, function: str, vector: str, lane: int, into: str) -> str:
        """``into`` with lane ``lane`` replaced by the C library's ``function`` of ``vector``'s lane."""
        self.libm.add(function)
        scalar, result, merged = self.fresh("l"), self.fresh("l"), self.fresh()
        self.lines.append(f"  {scalar} = extractelement {self.D} {vector}, i64 {lane}")
        self.lines.append(f"  {result} = call double @{function}(double {scalar}) #0")
        self.lines.append(f"  {merged} = insertelement {self.D} {into}, double {result}, i64 {lane}")
        return merged

    def _libm(self, function: str, a: str) -> str:
        value = "poison"
        for lane in range(self.width):
            value = self._libm_lane(function, a, lane, value)
        return value

    def _table(self, function: str, a: str, points: list[tuple[float, float]]) -> str:
        """``r_i`` where ``a == v_i``; the C library's ``function(a)`` in the other lanes only."""
        value, hit = self.constant(0.0)[0], None
        for v, r in reversed(points):
            equal = self.fresh()
            self.lines.append(f"  {equal} = fcmp oeq {self.D} {a}, {self.constant(v)[0]}")
            value = self._select(equal, self.constant(r)[0], value)
            if hit is None:
                hit = equal
            else:
                merged = self.fresh()
                self.lines.append(f"  {merged} = or {self.B} {hit}, {equal}")
                hit = merged
        for lane in range(self.width):
            flag = self.fresh("l")
            self.lines.append(f"  {flag} = extractelement {self.B} {hit}, i64 {lane}")
            call_block, join_block = self.fresh("b")[1:], self.fresh("b")[1:]
            self.lines.append(f"  br i1 {flag}, label %{join_block}, label %{call_block}")
            self.lines.append(f"{call_block}:")
            called = self._libm_lane(function, a, lane, value)
            self.lines.append(f"  br label %{join_block}")
            self.lines.append(f"{join_block}:")
            joined = self.fresh()
            self.lines.append(f"  {joined} = phi {self.D} [ {value}, %{self.block} ], [ {called}, %{call_block} ]")
            self.block, value = join_block, joined
        return value

    def expression(self, node) -> tuple[str, str]:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool):
                return "<" + ", ".join([f"i1 {int(node.value)}"] * self.width) + ">", "b"
            if type(node.value) in (int, float):
                return self.constant(float(node.value))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            if isinstance(node.operand, ast.Constant) and type(node.operand.value) in (int, float):
                return self.constant(-float(node.operand.value))
            operand = self._double_operand(node.operand)
            value = self.fresh()
            self.lines.append(f"  {value} = fneg {self.D} {operand}")
            return value, "d"
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "np":
            if node.attr in ("nan", "inf"):
                return self.constant(float(node.attr))
        if isinstance(node, ast.Name):
            if node.id == "t":
                return f"%t{self.width}", "d"
            if node.id in self.values:
                return self.values[node.id]
            raise NotImplementedError(f"vector kernels: unknown name {node.id!r}")
        if isinstance(node, ast.BinOp) and type(node.op) in _ARITHMETIC:
            a, b = self._double_operand(node.left), self._double_operand(node.right)
            value = self.fresh()
            self.lines.append(f"  {value} = {_ARITHMETIC[type(node.op)]} {self.D} {a}, {b}")
            return value, "d"
        if isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _COMPARE:
            a, b = self._double_operand(node.left), self._double_operand(node.comparators[0])
            value = self.fresh()
            self.lines.append(f"  {value} = fcmp {_COMPARE[type(node.ops[0])]} {self.D} {a}, {b}")
            return value, "b"
        if isinstance(node, ast.Call):
            return self._call(node)
        raise NotImplementedError(f"vector kernels: {ast.unparse(node)!r} is not supported")

    def _call(self, node) -> tuple[str, str]:
        function = ast.unparse(node.func)
        arguments = node.args
        if function == "_where":
            condition = self.as_bool(self.expression(arguments[0]))
            return self._select(condition, *(self._double_operand(a) for a in arguments[1:])), "d"
        if function in ("_min", "_max"):
            a, b = (self._double_operand(x) for x in arguments)
            wins, nan, either = self.fresh(), self.fresh(), self.fresh()
            self.lines.append(f"  {wins} = fcmp {'olt' if function == '_min' else 'ogt'} {self.D} {a}, {b}")
            self.lines.append(f"  {nan} = fcmp uno {self.D} {a}, {a}")
            self.lines.append(f"  {either} = or {self.B} {wins}, {nan}")
            return self._select(either, a, b), "d"
        if function in ("_and", "_or", "_not"):
            values = [self.expression(a) for a in arguments]
            if any(kind != "b" for _, kind in values):
                raise NotImplementedError("vector kernels: a logical operation on numbers")
            result = self.fresh()
            if function == "_not":
                true = "<" + ", ".join(["i1 1"] * self.width) + ">"
                self.lines.append(f"  {result} = xor {self.B} {values[0][0]}, {true}")
            else:
                self.lines.append(f"  {result} = {function[1:]} {self.B} {values[0][0]}, {values[1][0]}")
            return result, "b"
        if function in _INTRINSICS and len(arguments) == 1:
            return self._intrinsic(_INTRINSICS[function], self._double_operand(arguments[0])), "d"
        if function in _LIBM and len(arguments) == 1:      # a kernel's own call (kernels.kernel_evaluated)
            return self._libm(_LIBM[function], self._double_operand(arguments[0])), "d"
        if function.startswith("_at_") and function in self.helpers:
            name = self.helpers[function]
            a = self._double_operand(arguments[0])
            constants = [ast.literal_eval(x) for x in arguments[1:]]
            return self._table(name, a, list(zip(constants[0::2], constants[1::2]))), "d"
        raise NotImplementedError(f"vector kernels: the call {function!r} is not supported")

    def statement(self, node) -> None:
        if not (isinstance(node, ast.Assign) and len(node.targets) == 1):
            raise NotImplementedError(f"vector kernels: {ast.unparse(node)!r} is not supported")
        target, value = node.targets[0], node.value
        if isinstance(target, ast.Subscript):
            self.store(*_element(target), self.expression(value))
            return
        if not isinstance(target, ast.Name):
            raise NotImplementedError(f"vector kernels: {ast.unparse(node)!r} is not supported")
        if isinstance(value, ast.Subscript):
            self.values[target.id] = self.load(*_element(value))
        else:
            self.values[target.id] = self.expression(value)


def _element(node) -> tuple[str, int]:
    """``x[3, j]`` / ``p[2, jp]`` -> (array, row)."""
    if isinstance(node.value, ast.Name) and node.value.id in _ARRAYS and isinstance(node.slice, ast.Tuple):
        row, column = node.slice.elts
        if isinstance(row, ast.Constant) and isinstance(column, ast.Name) and column.id in ("j", "jp"):
            return node.value.id, int(row.value)
    raise NotImplementedError(f"vector kernels: the element {ast.unparse(node)!r} is not supported")


def _stage_statements(function: ast.FunctionDef) -> list:
    """The per-draw statements of a generated stage (its ``for j`` loop body, without ``jp = ...``)."""
    loops = [node for node in function.body if isinstance(node, ast.For)]
    if len(loops) != 1:
        raise NotImplementedError(f"vector kernels: {function.name} is not one loop over the draws")
    return [node for node in loops[0].body
            if not (isinstance(node, ast.Assign) and ast.unparse(node.targets[0]) == "jp")]


def _table_helpers(tree: ast.Module) -> dict[str, str]:
    """``{"_at_cos_2": "cos", ...}`` for the lookup helpers of the source (:mod:`aurv_drake.fast.kernels`)."""
    helpers = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name.startswith("_at_"):
            function = node.name[4:].rsplit("_", 1)[0]
            if f"np.{function}" not in _LIBM:
                raise NotImplementedError(f"vector kernels: lookup of {function!r}")
            helpers[node.name] = _LIBM[f"np.{function}"]
    return helpers


def stage_ir(function: ast.FunctionDef, helpers: dict[str, str]) -> tuple[str, set, set]:
    """The IR of one stage: ``(text, C-library functions, intrinsics)`` (module docstring).

    A call of a :data:`_LIBM` function left in a stage is one the kernel makes
    itself (:func:`aurv_drake.fast.kernels.kernel_evaluated`): the C library's.
    """
    statements = _stage_statements(function)
    bodies = []
    for tag, width, index, block in (("v", WIDTH, "%j", "vloop"), ("s", 1, "%jt", "tloop")):
        body = _Body(tag, width, index, block, helpers)
        for statement in statements:
            body.statement(statement)
        bodies.append(body)
    vector, tail = bodies
    rows = 1 + max((int(line.split("%row")[1].split(",")[0]) for b in bodies for line in b.lines
                    if "%row" in line), default=-1)
    text = [f"define void @{function.name}(double %t, ptr noalias %x, ptr noalias %p, ptr noalias %s, "
            "ptr noalias %out, i64 %n) {",
            "entry:",
            f"  %t.v = insertelement <{WIDTH} x double> poison, double %t, i64 0",
            f"  %t{WIDTH} = shufflevector <{WIDTH} x double> %t.v, <{WIDTH} x double> poison, "
            f"<{WIDTH} x i32> zeroinitializer",
            "  %t1 = insertelement <1 x double> poison, double %t, i64 0"]
    text += [f"  %row{r} = mul i64 {r}, %n" for r in range(rows)]
    text += [f"  %nv = and i64 %n, {-WIDTH}",
             "  %anyv = icmp sgt i64 %nv, 0",
             "  br i1 %anyv, label %vloop, label %vdone",
             "vloop:",
             "  %j = phi i64 [ 0, %entry ], [ %jn, %vlatch ]"]
    text += vector.lines
    text += ["  br label %vlatch", "vlatch:", f"  %jn = add i64 %j, {WIDTH}", "  %morev = icmp slt i64 %jn, %nv",
             "  br i1 %morev, label %vloop, label %vdone",
             "vdone:", "  %anyt = icmp slt i64 %nv, %n", "  br i1 %anyt, label %tloop, label %exit",
             "tloop:", "  %jt = phi i64 [ %nv, %vdone ], [ %jtn, %tlatch ]"]
    text += tail.lines
    text += ["  br label %tlatch", "tlatch:", "  %jtn = add i64 %jt, 1", "  %moret = icmp slt i64 %jtn, %n",
             "  br i1 %moret, label %tloop, label %exit", "exit:", "  ret void", "}"]
    intrinsics = {(name, b.width) for b in bodies for name in b.intrinsics}
    return "\n".join(text), vector.libm | tail.libm, intrinsics


def module_ir(source: str, stages: int) -> str:
    """The IR module of stages ``stage_0`` ... of a kernel plan's ``source``."""
    tree = ast.parse(source)
    helpers = _table_helpers(tree)
    functions = {node.name: node for node in tree.body if isinstance(node, ast.FunctionDef)}
    parts, calls, intrinsics = [], set(), set()
    for k in range(stages):
        text, used, needed = stage_ir(functions[f"stage_{k}"], helpers)
        parts.append(text)
        calls |= used
        intrinsics |= needed
    declarations = [f"declare double @{name}(double)" for name in sorted(calls)]
    declarations += [f"declare <{w} x double> @llvm.{name}.v{w}f64(<{w} x double>)" for name, w in sorted(intrinsics)]
    return "\n\n".join(declarations + parts + ["attributes #0 = { nobuiltin }"]) + "\n"


@lru_cache(maxsize=1)
def _target():
    import llvmlite.binding as llvm

    needed = ("create_pass_builder", "create_pipeline_tuning_options", "ObjectFileRef", "create_mcjit_compiler")
    if llvm.llvm_version_info[0] < 15 or not all(hasattr(llvm, name) for name in needed):
        # Opaque pointers (LLVM 15) and the new pass manager's API (tested with llvmlite 0.50, LLVM 22).
        raise NotImplementedError(f"vector kernels need llvmlite with LLVM >= 15 and {', '.join(needed)}; "
                                  f"found LLVM {llvm.llvm_version_info}")
    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    cpu, features = llvm.get_host_cpu_name(), llvm.get_host_cpu_features().flatten()
    machine = llvm.Target.from_default_triple().create_target_machine(cpu=cpu, features=features, opt=2)
    tag = hashlib.sha256(f"{llvm.llvm_version_info}|{cpu}|{features}".encode()).hexdigest()[:12]
    return llvm, machine, tag


def _compile(ir: str):
    llvm, machine, _ = _target()
    module = llvm.parse_assembly(ir)
    module.verify()
    options = llvm.create_pipeline_tuning_options(speed_level=2)
    builder = llvm.create_pass_builder(machine, options)
    builder.getModulePassManager().run(module, builder)
    return module


_FUNCTION = ctypes.CFUNCTYPE(None, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                             ctypes.c_void_p, ctypes.c_int64)


class _Stages:
    """Compiled vector stages, kept alive with their execution engine."""

    def __init__(self, engine, names):
        self._engine = engine
        self.functions = tuple(_FUNCTION(engine.get_function_address(name)) for name in names)


@lru_cache(maxsize=64)
def _stages(name: str, source: str, stages: int, directory: str | None) -> _Stages:
    llvm, machine, tag = _target()
    ir = module_ir(source, stages)
    path = None if directory is None else Path(directory) / f"{name}.vector-{tag}-{hashlib.sha256(ir.encode()).hexdigest()[:12]}.o"
    engine = llvm.create_mcjit_compiler(llvm.parse_assembly(""), machine)
    if path is not None and path.exists():
        engine.add_object_file(llvm.ObjectFileRef.from_data(path.read_bytes()))
    else:
        module = _compile(ir)
        code = machine.emit_object(module)
        if path is not None:
            with tempfile.NamedTemporaryFile("wb", dir=path.parent, suffix=".tmp", delete=False) as handle:
                handle.write(code)
            os.replace(handle.name, path)
        engine.add_object_file(llvm.ObjectFileRef.from_data(code))
    engine.finalize_object()
    return _Stages(engine, tuple(f"stage_{k}" for k in range(stages)))


def vector_stages(name: str, source: str, stages: int, directory: Path | None) -> tuple:
    """The plan's stages as vector code (module docstring): ctypes functions
    ``stage(t, x, p, s, out, n)`` of the arrays' data addresses and the draws ``n``.

    Every array must be C-contiguous float64 with ``n`` columns (``p`` too:
    broadcast a shared parameter first).  Compiled once per process, and its
    machine code cached in ``directory`` (if given) per CPU.  Raises
    NotImplementedError for a statement outside the supported subset.
    """
    return _stages(name, source, stages, None if directory is None else str(directory)).functions
