"""The pinned environment (issue 24): ``constraints.txt`` pins every package exactly, CI installs from
it, ``results.json`` records whether the installed versions match it, and a fresh run of the cheap
sections gives the committed report's numbers."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from importlib.metadata import PackageNotFoundError, distribution, version
from pathlib import Path

import numpy as np
import pytest
from packaging.requirements import Requirement

from study import lock, reproduce
from study.sections import Results

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "constraints.txt"
INSTALL_HINT = 'install from the lock: pip install -c constraints.txt ".[test]"'


def _project_requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return [Requirement(text) for text in project["dependencies"] + project["optional-dependencies"]["test"]]


def test_the_lock_parses_into_exact_pins():
    pins = lock.read_lock(LOCK)
    assert len(pins) >= len(_project_requirements())
    for name, pinned in pins.items():
        assert name == lock.canonical(name) and re.fullmatch(r"[0-9][0-9A-Za-z.+!-]*", pinned), (name, pinned)
    header = LOCK.read_text().splitlines()[:10]
    assert any("python -m study.lock" in line for line in header), "the lock says at its top how it was made"


def test_read_lock_rejects_anything_but_exact_pins(tmp_path):
    for text, message in (("numpy>=2\n", "not an exact pin"), ("numpy==2.4.6\nNumPy==2.4.6\n", "pinned twice"),
                          ("numpy==2.4.6 ; python_version < '3.12'\n", "not an exact pin")):
        path = tmp_path / "constraints.txt"
        path.write_text("# comment\n\n" + text)
        with pytest.raises(ValueError, match=message):
            lock.read_lock(path)


def test_the_lock_pins_every_dependency_of_pyproject_within_its_range():
    pins = lock.read_lock(LOCK)
    for requirement in _project_requirements():
        name = lock.canonical(requirement.name)
        assert name in pins, f"{requirement} (pyproject.toml) is not pinned in constraints.txt"
        assert requirement.specifier.contains(pins[name], prereleases=True), \
            f"constraints.txt pins {name}=={pins[name]}, outside pyproject.toml's {requirement}"
        for extra in requirement.extras:      # dask[distributed] -> distributed
            for text in distribution(name).requires or []:
                child = Requirement(text)
                if child.marker is not None and "extra" in str(child.marker) \
                        and child.marker.evaluate({"extra": extra}):
                    assert lock.canonical(child.name) in pins, f"{child.name} ({requirement}) is not pinned"


def test_the_lock_pins_exactly_what_the_project_installs():
    """The closure of pyproject.toml's requirements over the installed metadata (what
    ``python -m study.lock`` writes) is the set of pins: no dependency floats, no pin is stale."""
    found = lock.closure(lock.project_requirements(ROOT / "pyproject.toml"))
    pins = lock.read_lock(LOCK)
    assert not set(found.versions) - set(pins), \
        f"installed as dependencies but not pinned: {sorted(set(found.versions) - set(pins))} " \
        "(regenerate the lock: python -m study.lock)"
    assert not set(pins) - set(found.versions), \
        f"pinned but required by nothing: {sorted(set(pins) - set(found.versions))} (python -m study.lock)"


def test_the_installed_versions_match_the_lock():
    """CI installs from the lock, so every pinned package is installed at its pin."""
    mismatches = []
    for name, pinned in sorted(lock.read_lock(LOCK).items()):
        try:
            installed = version(name)
        except PackageNotFoundError:
            installed = "not installed"
        if installed != pinned:
            mismatches.append(f"{name}: installed {installed}, constraints.txt pins {pinned}")
    assert not mismatches, f"{len(mismatches)} package(s) differ from the lock ({INSTALL_HINT}):\n  " \
        + "\n  ".join(mismatches)


def test_environment_section_reports_the_match():
    environment = reproduce.environment_section(reproduce.RunConfig(), Results())
    record = environment["lock"]
    json.dumps(record)                                  # results.json material
    pins = lock.read_lock(LOCK)
    assert record["file"] == "constraints.txt" and len(record["sha256"]) == 64
    assert set(record["packages"]) == set(pins)
    for name, entry in record["packages"].items():
        assert entry == {"pinned": pins[name], "installed": version(name), "matches_lock": True}, name
    assert record["matches_lock"] is True and record["mismatches"] == []
    assert environment["packages"]["cvxpy"] == record["packages"]["cvxpy"]["installed"]


def test_environment_section_says_when_the_machine_is_not_pinned(tmp_path, monkeypatch):
    """A report made off the lock says so: per package and overall."""
    path = tmp_path / "constraints.txt"
    path.write_text(LOCK.read_text().replace(f"cvxpy=={version('cvxpy')}\n", "cvxpy==1.0.0\n")
                    + "not-a-package-of-this-venv==1.0\n")
    monkeypatch.setattr(lock, "lock_path", lambda: path)
    record = reproduce.environment_section(reproduce.RunConfig(), Results())["lock"]
    assert record["matches_lock"] is False
    assert record["mismatches"] == ["cvxpy", "not-a-package-of-this-venv"]
    assert record["packages"]["cvxpy"] == {"pinned": "1.0.0", "installed": version("cvxpy"), "matches_lock": False}
    assert record["packages"]["not-a-package-of-this-venv"]["installed"] == "not installed"
    assert record["packages"]["numpy"]["matches_lock"] is True
    missing = lock.status(tmp_path / "absent.txt")
    assert missing["matches_lock"] is False and missing["file"] is None and "no constraints.txt" in missing["reason"]


def test_readme_commands_install_from_the_lock_and_ci_finds_the_test_command():
    readme = (ROOT / "README.md").read_text().splitlines()
    pattern = re.search(r"grep -m1 -F '([^']+)' README\.md", (ROOT / ".ci" / "run").read_text()).group(1)
    test_lines = [line for line in readme if pattern in line]
    assert test_lines and "pip install -c constraints.txt \".[test]\"" in test_lines[0]
    assert test_lines[0].endswith("python -m pytest")
    assert any("pip install -c constraints.txt . && python -m study.reproduce" in line for line in readme)


# --- a fresh run of the cheap sections against the committed report -------------------------------

#: The linearization is arithmetic on the model (no solver, no iteration): relative 1e-9, entry by
#: entry (an absolute 1e-12 where the committed entry is zero).
LINEARIZATION_RTOL = 1e-9
#: Numbers an SDP solve gives (the drake/cvxpy designs, their certificates, the uncertainty margins
#: found by bisection on SDP feasibility): relative 1e-3 of each array's largest entry.  Clarabel
#: stops at its default tolerances (gaps and residuals 1e-8), where the optimum is flat, so the
#: solution is only that well determined: perturbing the vertices' entries by 2e-16 relative (one
#: rounding, e.g. another CPU's BLAS kernels) moved the horizontal Drake design by up to 4e-5 in K
#: and 1.4e-4 in P_min_eig (190 draws), the others by < 1e-7.  1e-3 is seven times that, and the
#: bound the suite holds the two stacks to (tests/test_study_cli.py).  A change of the solver
#: stack itself (e.g. cvxpy 1.9.3 -> 1.9.4: 2e-5 in the gains) is caught exactly by the version
#: tests above, not here.  On one machine with the pinned wheels the run repeats bit for bit.
SDP_RTOL = 1e-3
#: The audit of the paper's printed design (eigenvalues, K = R^-1 G^T P): linear algebra, 1e-9
#: entry by entry.
AUDIT_RTOL = 1e-9
ABS_FLOOR = 1e-12        # for entries that are exactly zero in the committed report


def _group(path: str) -> str:
    if path.startswith("linearization"):
        return "linearization"
    return "audit" if ".paper." in path else "sdp"


def _tolerance(path: str) -> float:
    return {"linearization": LINEARIZATION_RTOL, "audit": AUDIT_RTOL, "sdp": SDP_RTOL}[_group(path)]


def _numbers(node) -> bool:
    return isinstance(node, (int, float)) and not isinstance(node, bool)


def _compare(ours, committed, path: str, differences: list, problems: list) -> None:
    """Collect (relative difference / tolerance, path, relative difference, tolerance) per number or
    numeric array; structural and string/bool differences go to ``problems``."""
    if isinstance(committed, dict):
        if not isinstance(ours, dict) or ours.keys() != committed.keys():
            problems.append(f"{path}: keys {sorted(ours) if isinstance(ours, dict) else ours!r} here, "
                            f"{sorted(committed)} committed")
            return
        for key in committed:
            if key == "seconds" or key.endswith("_seconds"):
                continue
            _compare(ours[key], committed[key], f"{path}.{key}", differences, problems)
        return
    array = np.asarray(committed, dtype=object)
    if isinstance(committed, list) and array.size and all(_numbers(v) for v in array.ravel()):
        ours_array = np.asarray(ours, dtype=float)
        if ours_array.shape != array.shape:
            problems.append(f"{path}: shape {ours_array.shape} here, {array.shape} committed")
            return
        reference = np.asarray(committed, dtype=float)
        if _group(path) == "sdp":               # relative to the array's largest entry
            scale = max(float(np.max(np.abs(reference))), ABS_FLOOR)
        else:                                   # entry by entry
            scale = np.maximum(np.abs(reference), ABS_FLOOR)
        relative = float(np.max(np.abs(ours_array - reference) / scale))
    elif _numbers(committed) and _numbers(ours):
        relative = abs(ours - committed) / max(abs(committed), ABS_FLOOR)
    elif isinstance(committed, list):
        if not isinstance(ours, list) or len(ours) != len(committed):
            problems.append(f"{path}: {ours!r} here, {committed!r} committed")
            return
        for i, (a, b) in enumerate(zip(ours, committed)):
            _compare(a, b, f"{path}[{i}]", differences, problems)
        return
    else:
        if ours != committed:
            problems.append(f"{path}: {ours!r} here, {committed!r} committed")
        return
    tolerance = _tolerance(path)
    differences.append((relative / tolerance, path, relative, tolerance))


@pytest.mark.slow
def test_a_fresh_run_gives_the_committed_linearization_and_synthesis(tmp_path):
    """``python -m study.reproduce --only linearization --only synthesis`` in a new process equals the
    committed ``report/results.json`` within the tolerances above (largest difference printed)."""
    out = tmp_path / "run"
    command = [sys.executable, "-m", "study.reproduce", "--only", "linearization", "--only", "synthesis",
               "--no-render", "--out", str(out)]
    run = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    ours = json.loads((out / "results.json").read_text())
    committed = json.loads((ROOT / "report" / "results.json").read_text())
    differences, problems = [], []
    for section in ("linearization", "synthesis"):
        _compare(ours[section], committed[section], section, differences, problems)
    assert not problems, "differs from report/results.json:\n  " + "\n  ".join(problems[:20])
    assert len(differences) > 50
    ratio, path, relative, tolerance = max(differences)
    largest = {group: max((d for d in differences if _group(d[1]) == group), default=None)
               for group in ("linearization", "audit", "sdp")}
    summary = "; ".join(f"{group}: {d[2]:.3g} at {d[1]} (tolerance {d[3]:g})"
                        for group, d in largest.items() if d is not None)
    assert ratio <= 1.0, (f"largest difference from report/results.json: {path} relative {relative:.3g} > "
                          f"{tolerance:g} (largest per tolerance: {summary}); regenerate the report with "
                          "python -m study.reproduce if the change is intended")
