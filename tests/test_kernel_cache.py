"""The kernel cache heals (aurv_drake.fast.kernels.compiled_functions).

A cache entry ``<name>`` is three kinds of files in :func:`~aurv_drake.fast.kernels.cache_directory`:
the generated module ``<name>.py``, numba's ``__pycache__/<name>.*.nbi`` (index) and ``.nbc`` (machine
code), and ``<name>.sha256``, the digest of numba's files recorded after they were written.  Every kind
is damaged here in turn; the next load must give the right numbers, say so in exactly one
:class:`~aurv_drake.fast.kernels.KernelCacheWarning` naming the cache folder, and leave a valid entry
(a further load is silent and takes numba's files from the cache).

The cache folder is per numba, Python and kernel-helpers version: numba compiles the helpers into
each kernel, so a kernel cached with other helpers is not loaded (a new folder, no warning).

Where nothing that would be loaded is wrong, there is no warning (decided from the code of
``_verified_module``): a fresh cache (no files), and an entry whose module file is missing (its numba
files and digest then belong to no module: deleted silently as stale, and the entry compiled new).  A
missing digest next to numba's files *is* a warning: those files cannot be verified, so they are not
used (the same path as a wrong digest).

Most cases run in this process (``compiled_functions.cache_clear()`` and the module popped from
``sys.modules`` between loads: what a new process starts with); three run as the realistic case, a
new ``python -c`` per load, which must exit 0 with the warning as one line on stderr.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from aurv_drake.fast import kernels
from aurv_drake.fast.kernels import KernelCacheWarning, compiled_functions

ROOT = Path(__file__).resolve().parents[1]
NAME = "aurv_test_cache_probe"
SIGNATURE = "void(float64[::1], float64[::1])"
#: A small generated module, calling a kernel helper as the generated kernels do.
SOURCE = textwrap.dedent('''\
    import numpy as np

    from aurv_drake.fast.kernel_helpers import maximum, where


    def f(x, out):
        for i in range(x.shape[0]):
            out[i] = where(x[i] > 2.0, -1.0, maximum(x[i], 0.5) * 3.0 + 0.25)
    ''')
X = np.array([0.0, 1.0, 2.5, -0.0, np.nan, np.inf])
EXPECTED = np.where(X > 2.0, -1.0, np.maximum(X, 0.5) * 3.0 + 0.25)


def _entry(directory: Path) -> dict[str, Path]:
    files = kernels._numba_files(directory, NAME)
    return {"py": directory / f"{NAME}.py", "sha256": directory / f"{NAME}.sha256",
            "nbi": next(f for f in files if f.suffix == ".nbi"), "nbc": next(f for f in files if f.suffix == ".nbc")}


def _flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    for i in range(len(data) // 3, len(data) // 3 + 8):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def _record_digest(directory: Path) -> None:
    """The digest of numba's files as they are now (damage done before the digest was written)."""
    (directory / f"{NAME}.sha256").write_text(kernels._digest(kernels._numba_files(directory, NAME)))


#: case -> (damage, the reason the warning gives, or None: no warning).
CASES = {
    "py-truncated": (lambda e, d: e["py"].write_bytes(e["py"].read_bytes()[:40]), "held other source"),
    "py-emptied": (lambda e, d: e["py"].write_bytes(b""), "held other source"),
    "py-garbage": (lambda e, d: e["py"].write_bytes(b"def f(x, out):\n    out[:] = 7.0\n"), "held other source"),
    "py-invalid-utf-8": (lambda e, d: e["py"].write_bytes(b"import numpy\n\xff\xfe\xc3(\n"),
                         "could not be read (UnicodeDecodeError)"),
    "py-missing": (lambda e, d: e["py"].unlink(), None),
    "nbi-emptied": (lambda e, d: e["nbi"].write_bytes(b""), "do not match their recorded digest"),
    "nbi-flipped": (lambda e, d: _flip(e["nbi"]), "do not match their recorded digest"),
    "nbc-emptied": (lambda e, d: e["nbc"].write_bytes(b""), "do not match their recorded digest"),
    "nbc-flipped": (lambda e, d: _flip(e["nbc"]), "do not match their recorded digest"),
    "nbc-missing": (lambda e, d: e["nbc"].unlink(), "do not match their recorded digest"),
    "sha256-wrong": (lambda e, d: e["sha256"].write_text("0" * 64), "do not match their recorded digest"),
    "sha256-missing": (lambda e, d: e["sha256"].unlink(), "do not match their recorded digest"),
    "sha256-not-text": (lambda e, d: e["sha256"].write_bytes(b"\xff\xfe\x00"), "do not match their recorded digest"),
    "numba-files-missing": (lambda e, d: (e["nbi"].unlink(), e["nbc"].unlink()), None),
    # Damage the digest cannot see (recorded after it): numba's loader fails, the entry is compiled again.
    "nbc-emptied-digest-recorded": (lambda e, d: (e["nbc"].write_bytes(b""), _record_digest(d)),
                                     "could not be loaded (EOFError"),
    "nbi-emptied-digest-recorded": (lambda e, d: (e["nbi"].write_bytes(b""), _record_digest(d)),
                                     "could not be loaded (EOFError"),
}


def _load() -> list[warnings.WarningMessage]:
    """One load as a new process would do it; the KernelCacheWarnings it gave."""
    compiled_functions.cache_clear()
    sys.modules.pop(NAME, None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (f,) = compiled_functions(NAME, SOURCE, ("f",), SIGNATURE)
    out = np.empty_like(X)
    f(X, out)
    np.testing.assert_array_equal(out, EXPECTED)
    return [w for w in caught if issubclass(w.category, KernelCacheWarning)]


def _assert_valid(directory: Path) -> None:
    files = kernels._numba_files(directory, NAME)
    assert {f.suffix for f in files} == {".nbi", ".nbc"}
    assert (directory / f"{NAME}.py").read_text() == SOURCE
    assert (directory / f"{NAME}.sha256").read_text() == kernels._digest(files)
    assert not list(directory.glob(".*.tmp")) and not list((directory / "__pycache__").glob("*.tmp*"))


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """A cache holding the probe's entry, compiled into a fresh cache (silently)."""
    root = tmp_path_factory.mktemp("kernel-cache-template")
    previous = os.environ.get("AURV_DRAKE_CACHE")
    os.environ["AURV_DRAKE_CACHE"] = str(root)
    try:
        directory = kernels.cache_directory()
        assert directory.parent == root and not any(directory.iterdir())
        assert _load() == []
        _assert_valid(directory)
    finally:
        if previous is None:
            os.environ.pop("AURV_DRAKE_CACHE")
        else:
            os.environ["AURV_DRAKE_CACHE"] = previous
        compiled_functions.cache_clear()
        sys.modules.pop(NAME, None)
    return root


def _copy(template: Path, tmp_path: Path) -> Path:
    root = tmp_path / "cache"
    shutil.copytree(template, root)
    return root


def test_a_warm_cache_loads_silently_without_compiling(template, tmp_path, monkeypatch):
    monkeypatch.setenv("AURV_DRAKE_CACHE", str(_copy(template, tmp_path)))
    directory = kernels.cache_directory()
    machine_code = _entry(directory)["nbc"]
    before = machine_code.read_bytes(), machine_code.stat().st_mtime_ns
    try:
        assert _load() == []
        assert _load() == []
    finally:
        compiled_functions.cache_clear()
        sys.modules.pop(NAME, None)
    assert (machine_code.read_bytes(), machine_code.stat().st_mtime_ns) == before     # numba did not write it
    _assert_valid(directory)


@pytest.mark.parametrize("case", list(CASES))
def test_a_damaged_entry_is_compiled_again_with_one_warning(case, template, tmp_path, monkeypatch):
    damage, reason = CASES[case]
    monkeypatch.setenv("AURV_DRAKE_CACHE", str(_copy(template, tmp_path)))
    directory = kernels.cache_directory()
    damage(_entry(directory), directory)
    try:
        caught = _load()
        if reason is None:
            assert caught == [], [str(w.message) for w in caught]
        else:
            assert len(caught) == 1, [str(w.message) for w in caught]
            message = str(caught[0].message)
            assert str(directory) in message and NAME in message and reason in message, message
            assert "\n" not in message
        _assert_valid(directory)
        machine_code = _entry(directory)["nbc"]
        written = machine_code.read_bytes(), machine_code.stat().st_mtime_ns
        assert _load() == []                                    # the entry left behind is valid ...
        assert (machine_code.read_bytes(), machine_code.stat().st_mtime_ns) == written    # ... and used
    finally:
        compiled_functions.cache_clear()
        sys.modules.pop(NAME, None)
    _assert_valid(directory)


_STEP = textwrap.dedent(f"""\
    import numpy as np
    from aurv_drake.fast.kernels import compiled_functions
    (f,) = compiled_functions({NAME!r}, {SOURCE!r}, ("f",), {SIGNATURE!r})
    x = np.array([0.0, 1.0, 2.5, -0.0, np.nan, np.inf])
    out = np.empty_like(x)
    f(x, out)
    print(out.tobytes().hex())
    """)


def _printed(stdout: str) -> np.ndarray:
    return np.frombuffer(bytes.fromhex(stdout.strip()), dtype=float)


def _step(root: Path, package: Path = ROOT) -> subprocess.CompletedProcess:
    """A new process loading the probe from the cache ``root``, with ``aurv_drake`` from ``package``."""
    env = dict(os.environ, AURV_DRAKE_CACHE=str(root), PYTHONPATH=str(package))
    env.pop("PYTHONWARNINGS", None)
    return subprocess.run([sys.executable, "-c", _STEP], cwd=package, env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.slow
def test_in_new_processes_the_warning_is_one_line_on_stderr_and_the_run_succeeds(tmp_path):
    """Realistic: every load a new ``python -c``.  A fresh cache compiles silently; each damage then gives
    exit status 0, the right numbers and one warning line naming the folder; the next process is silent."""
    template = tmp_path / "template"
    fresh = _step(template)
    assert fresh.returncode == 0 and fresh.stderr == "", fresh.stderr
    np.testing.assert_array_equal(_printed(fresh.stdout), EXPECTED)
    for case in ("nbc-flipped", "py-invalid-utf-8", "nbc-emptied-digest-recorded"):
        damage, reason = CASES[case]
        root = tmp_path / case
        shutil.copytree(template, root)
        directory = next(root.iterdir())
        damage(_entry(directory), directory)
        damaged = _step(root)
        assert damaged.returncode == 0, (case, damaged.stderr)
        lines = damaged.stderr.splitlines()
        assert len(lines) == 1 and "KernelCacheWarning" in lines[0] and str(directory) in lines[0] \
            and reason in lines[0], (case, damaged.stderr)
        np.testing.assert_array_equal(_printed(damaged.stdout), EXPECTED, err_msg=case)
        again = _step(root)
        assert again.returncode == 0 and again.stderr == "" and again.stdout == damaged.stdout, (case, again.stderr)
        _assert_valid(directory)


@pytest.mark.slow
def test_processes_compiling_one_kernel_at_once_take_turns(tmp_path):
    """The first run on an empty cache: several workers compile the same kernel at the same moment.  Each
    holds the entry's lock while it verifies, compiles and records the digest, so none reads the others'
    numba files before their digest is written: every process is silent and right (before the lock, a
    study run on an empty cache printed "had numba files that do not match their recorded digest")."""
    env = dict(os.environ, AURV_DRAKE_CACHE=str(tmp_path), PYTHONPATH=str(ROOT))
    env.pop("PYTHONWARNINGS", None)
    processes = [subprocess.Popen([sys.executable, "-c", _STEP], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for _ in range(6)]
    outcomes = [(process.wait(timeout=300), *process.communicate()) for process in processes]
    for code, stdout, stderr in outcomes:
        assert code == 0 and stderr == "", stderr
        np.testing.assert_array_equal(_printed(stdout), EXPECTED)
    _assert_valid(next(tmp_path.iterdir()))


@pytest.mark.slow
def test_a_cache_compiled_with_other_kernel_helpers_is_not_used(tmp_path):
    """numba compiles the helpers (aurv_drake.fast.kernel_helpers) into each kernel that calls them, and a
    kernel is named after its own source: a kernel cached with other helpers must not be loaded (it was,
    with the old helpers' machine code, before the helpers' digest became part of the cache folder)."""
    package = tmp_path / "package"
    shutil.copytree(ROOT / "aurv_drake", package / "aurv_drake", ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    first = _step(cache, package)
    assert first.returncode == 0 and first.stderr == "", first.stderr
    np.testing.assert_array_equal(_printed(first.stdout), EXPECTED)
    helpers = package / "aurv_drake" / "fast" / "kernel_helpers.py"
    text = helpers.read_text()
    anchor = "def maximum(a, b):\n    return a if a > b or a != a else b\n"
    assert text.count(anchor) == 1
    helpers.write_text(text.replace(anchor, "def maximum(a, b):\n    return a if a > b else b\n"))   # NaN loses
    changed = _step(cache, package)
    assert changed.returncode == 0 and changed.stderr == "", changed.stderr
    expected = np.where(X > 2.0, -1.0, np.where(np.isnan(X), 0.5, np.maximum(X, 0.5)) * 3.0 + 0.25)
    np.testing.assert_array_equal(_printed(changed.stdout), expected)           # the new helper's numbers
    assert len(list(cache.iterdir())) == 2                                      # one folder per helpers


def test_an_unwritable_cache_compiles_in_memory(tmp_path, monkeypatch):
    """A cache that cannot be written is no cache: compiled in memory, the same numbers, nothing written."""
    from pydrake.symbolic import Variable, cos, max as sym_max

    from aurv_drake.fast.compiled import numpy_function
    from aurv_drake.fast.kernels import Kernel, kernel_plan

    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    monkeypatch.setenv("AURV_DRAKE_CACHE", str(blocked))
    assert kernels.cache_directory() is None
    compiled_functions.cache_clear()
    sys.modules.pop(NAME, None)
    try:
        assert _load() == []
    finally:
        compiled_functions.cache_clear()
    assert NAME not in sys.modules and blocked.read_text() == "not a directory"

    t, a = Variable("t"), Variable("a")
    expressions = [cos(a) * t + 0.125, sym_max(a, 0.25 * t)]
    arguments = {"t": [t], "x": [a]}
    x = np.linspace(-2.0, 2.0, 11)[None, :]
    expected = numpy_function(expressions, arguments, into=True)(t=1.5, x=x, out=np.empty((2, 11)))
    got = Kernel(kernel_plan(expressions, arguments))(1.5, x, np.zeros((0, 1)), np.empty((2, 11)))
    assert got.tobytes() == expected.tobytes()


def test_a_batch_kernel_is_written_to_the_cache_once(tmp_path, monkeypatch):
    """A batch kernel compiled into a fresh cache leaves its stages' source and verified numba files; a second
    Kernel of the same plan (a new process: the in-process cache cleared) loads them."""
    from pydrake.symbolic import Variable, cos, max as sym_max

    from aurv_drake.fast.compiled import numpy_function
    from aurv_drake.fast.kernels import Kernel, kernel_name, kernel_plan

    monkeypatch.setenv("AURV_DRAKE_CACHE", str(tmp_path / "cache"))
    directory = kernels.cache_directory()
    t, a = Variable("t"), Variable("a")
    expressions = [cos(a) * t + 0.375, sym_max(a, 0.25 * t)]
    arguments = {"t": [t], "x": [a]}
    x = np.linspace(-2.0, 2.0, 11)[None, :]
    expected = numpy_function(expressions, arguments, into=True)(t=1.5, x=x, out=np.empty((2, 11)))
    plan = kernel_plan(expressions, arguments)
    name = kernel_name(plan.source)
    results, machine_code = [], None
    try:
        for _ in range(2):
            compiled_functions.cache_clear()
            sys.modules.pop(name, None)
            with warnings.catch_warnings():
                warnings.simplefilter("error", KernelCacheWarning)
                results.append(Kernel(plan, name)(1.5, x, np.zeros((0, 1)), np.empty((2, 11))))
            files = kernels._numba_files(directory, name)
            stamp = [(f.name, f.stat().st_mtime_ns) for f in files]
            assert machine_code in (None, stamp)
            machine_code = stamp
    finally:
        compiled_functions.cache_clear()
        sys.modules.pop(name, None)
    assert (directory / f"{name}.py").read_text() == plan.source
    assert len(files) == 2 * plan.stages                # an index and a machine-code file per stage
    assert (directory / f"{name}.sha256").read_text() == kernels._digest(files)
    for got in results:
        assert got.tobytes() == expected.tobytes()
