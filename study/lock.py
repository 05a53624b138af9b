"""The pinned environment: write ``constraints.txt`` and check an installation against it.

``constraints.txt`` (repository root) pins, with ``==``, every package that ``pip install ".[test]"``
installs: the runtime dependencies of ``pyproject.toml``, its ``test`` extra, and everything they
require (the installed packages' own metadata, markers evaluated here, extras followed).  The
README's set-up commands install with it (``pip install -c constraints.txt ".[test]"``), so a fresh
machine gets the versions the committed report was made with.

Regenerate it (from the repository root) from a fresh, unconstrained installation, which takes the
newest releases the ranges of ``pyproject.toml`` allow::

    python3 -m venv /tmp/venv-lock && . /tmp/venv-lock/bin/activate && pip install ".[test]" \\
        && python -m study.lock

``python -m study.lock --check`` exits 1 (saying what differs) when the file is not what the current
environment would write.  :func:`status` is what ``results.json`` records (``environment.lock``):
every pinned package's installed version and whether it matches its pin.

The closure is computed from the *installed* packages, so nothing is fetched; the project itself
and whatever else happens to be installed (but is not required) are left out.  Requirements whose
environment markers are false here (e.g. ``tomli; python_version < "3.11"``) are listed in the
file's header, unpinned: the lock is exact for the platform it was generated on (its header says
which), the one CI runs.
"""

from __future__ import annotations

import argparse
import hashlib
import platform
import re
import sys
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, distribution, version
from pathlib import Path
from study.progress import plain_text

#: The lock file's name, at the repository root.
LOCK_NAME = "constraints.txt"
#: The optional-dependency groups of pyproject.toml that the lock covers besides the runtime ones.
EXTRAS = ("test",)

_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)$")


def canonical(name: str) -> str:
    """PEP 503 normalized name (``PyYAML`` -> ``pyyaml``, ``nest_asyncio2`` -> ``nest-asyncio2``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def root() -> Path:
    """The repository root: this file's parent's parent when it holds pyproject.toml (a source tree),
    else the current directory (an installed ``study`` run from the checkout)."""
    here = Path(__file__).resolve().parents[1]
    return here if (here / "pyproject.toml").is_file() else Path.cwd()


def lock_path() -> Path:
    """Where ``constraints.txt`` is looked for (see :func:`root`)."""
    here = Path(__file__).resolve().parents[1] / LOCK_NAME
    return here if here.is_file() else Path.cwd() / LOCK_NAME


def read_lock(path: Path | None = None) -> dict[str, str]:
    """``{canonical name: pinned version}`` of a constraints file; ValueError on any line that is not
    a comment, blank, or ``name==version``, and on a package pinned twice."""
    path = lock_path() if path is None else Path(path)
    pins: dict[str, str] = {}
    for number, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        match = _PIN.match(line)
        if match is None:
            raise ValueError(f"{path.name}:{number}: not an exact pin (name==version): {raw!r}")
        name = canonical(match.group(1))
        if name in pins:
            raise ValueError(f"{path.name}:{number}: {name} is pinned twice")
        pins[name] = match.group(2)
    return pins


def _same_version(installed: str, pinned: str) -> bool:
    try:
        from packaging.version import Version

        return Version(installed) == Version(pinned)
    except Exception:           # packaging absent, or a version it cannot parse: compare the strings
        return installed == pinned


def status(path: Path | None = None) -> dict:
    """Every pinned package's installed version and whether it matches its pin (``results.json``
    ``environment.lock``): ``{"file", "sha256", "matches_lock", "mismatches", "packages": {name:
    {"pinned", "installed", "matches_lock"}}}``; without a lock file, ``matches_lock`` is false and
    ``file`` is None."""
    path = lock_path() if path is None else Path(path)
    if not path.is_file():
        return {"file": None, "sha256": None, "matches_lock": False, "mismatches": [],
                "packages": {}, "reason": f"no {LOCK_NAME} found (looked in {path.parent})"}
    packages = {}
    for name, pinned in sorted(read_lock(path).items()):
        try:
            installed = version(name)
        except PackageNotFoundError:
            installed = "not installed"
        packages[name] = {"pinned": pinned, "installed": installed,
                          "matches_lock": installed != "not installed" and _same_version(installed, pinned)}
    mismatches = [name for name, entry in packages.items() if not entry["matches_lock"]]
    return {"file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "matches_lock": not mismatches, "mismatches": mismatches, "packages": packages}


def project_requirements(pyproject: Path | None = None, extras: tuple[str, ...] = EXTRAS) -> list[str]:
    """The requirement strings of pyproject.toml's ``[project] dependencies`` and the ``extras`` groups."""
    import tomllib

    pyproject = root() / "pyproject.toml" if pyproject is None else Path(pyproject)
    project = tomllib.loads(pyproject.read_text())["project"]
    requirements = list(project.get("dependencies", []))
    for extra in extras:
        requirements += project.get("optional-dependencies", {}).get(extra, [])
    return requirements


@dataclass
class Closure:
    """What ``pip install ".[test]"`` installed: ``{canonical name: version}``, who required each,
    and the requirements skipped because their markers are false here."""

    versions: dict[str, str] = field(default_factory=dict)
    required_by: dict[str, set[str]] = field(default_factory=dict)
    skipped: dict[str, set[str]] = field(default_factory=dict)     # "name; marker" -> required by


def closure(requirements: list[str], project: str = "aurv-drake") -> Closure:
    """The installed packages ``requirements`` need, transitively (installed metadata, markers and
    extras followed).  RuntimeError when one is not installed or its version does not satisfy a
    requirement (run it where ``pip install ".[test]"`` was done)."""
    from packaging.requirements import Requirement

    result = Closure()
    pending = [(Requirement(text), project) for text in requirements]
    seen: set[tuple[str, frozenset[str]]] = set()
    problems = []
    while pending:
        requirement, parent = pending.pop()
        name = canonical(requirement.name)
        try:
            dist = distribution(name)
        except PackageNotFoundError:
            problems.append(f"{requirement} (required by {parent}) is not installed")
            continue
        installed = dist.version
        if not requirement.specifier.contains(installed, prereleases=True):
            problems.append(f"{name} {installed} does not satisfy {requirement} (required by {parent})")
        result.versions[name] = installed
        result.required_by.setdefault(name, set()).add(parent)
        key = (name, frozenset(canonical(e) for e in requirement.extras))
        if key in seen:
            continue
        seen.add(key)
        contexts = [""] + sorted(key[1])
        for text in dist.requires or []:
            child = Requirement(text)
            if child.marker is None or any(child.marker.evaluate({"extra": e}) for e in contexts):
                pending.append((child, name))
            elif "extra" not in str(child.marker):      # an environment marker false on this machine
                result.skipped.setdefault(f"{child}", set()).add(name)
    if problems:
        raise RuntimeError("the environment is not an installation of the project:\n  " + "\n  ".join(problems))
    return result


def render(found: Closure) -> str:
    """The text of ``constraints.txt`` for ``found``."""
    python = f"CPython {platform.python_version()}" if platform.python_implementation() == "CPython" \
        else f"{platform.python_implementation()} {platform.python_version()}"
    lines = [
        "# Exact pins of every package `pip install \".[test]\"` installs: the runtime dependencies of",
        "# pyproject.toml, its `test` extra, and everything they require (the project itself excluded).",
        "# Install with them: pip install -c constraints.txt \".[test]\"   (or `.` for the study alone).",
        "#",
        "# Generated by `python -m study.lock` (study/lock.py; do not edit by hand) from the packages",
        "# installed in the current environment. To move to newer releases, from the repository root:",
        "#   python3 -m venv /tmp/venv-lock && . /tmp/venv-lock/bin/activate && pip install \".[test]\" \\",
        "#     && python -m study.lock",
        "# then regenerate report/ (python -m study.reproduce) and commit both.",
        f"# Generated on {python}, {platform.system()} {platform.machine()}: exact for that platform.",
    ]
    if found.skipped:
        lines += ["#", "# Not pinned (environment markers false there; pip resolves them freely elsewhere):"]
        lines += [f"#   {text}   (required by {', '.join(sorted(by))})" for text, by in sorted(found.skipped.items())]
    lines.append("")
    lines += [f"{name}=={found.versions[name]}" for name in sorted(found.versions)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m study.lock", description=plain_text(__doc__.split("\n\n")[0]))
    parser.add_argument("--out", type=Path, default=None, help=f"where to write (default: <root>/{LOCK_NAME})")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if the file differs from what this environment gives")
    args = parser.parse_args(argv)
    out = root() / LOCK_NAME if args.out is None else args.out
    try:
        text = render(closure(project_requirements()))
    except RuntimeError as error:
        print(error, file=sys.stderr)
        return 1
    if args.check:
        current = out.read_text() if out.is_file() else ""
        if current == text:
            print(f"{out} is up to date ({len(read_lock(out))} pins)")
            return 0
        import difflib

        sys.stdout.writelines(difflib.unified_diff(current.splitlines(True), text.splitlines(True),
                                                   str(out), "this environment"))
        return 1
    out.write_text(text)
    print(f"wrote {out} ({len(read_lock(out))} pins)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
