"""Mutation check: the suite fails on each deliberate fault (issue 15).

Run on demand (not collected by pytest: the file name does not match
``test_*.py`` and the work happens under ``if __name__ == "__main__"``)::

    python tests/mutation_check.py            # the relevant test files per mutation
    python tests/mutation_check.py --suite    # the whole suite per mutation (slower)
    python tests/mutation_check.py --only b   # some mutations

For each mutation the repository is copied to a scratch directory
(``shutil.copytree``, without ``.git``, ``.venv``, ``report``), one textual
substitution is applied there (never in the working tree, never committed)
and pytest runs in the copy with the copy first on ``PYTHONPATH`` (checked:
``aurv_drake`` must import from the copy).  Every substitution names its
anchor text and the script stops with an error if the anchor is not found
exactly once, so a refactoring of the target cannot turn a mutation into a
silent no-op.  A test "catches" a mutation if it fails with the mutation and
passes on the unmutated copy (the baseline run), so failures from unrelated
work in progress are not counted.

Result of ``python tests/mutation_check.py`` (relevant files; the script
prints every catching test, a selection is listed; ``+`` marks a test added
for this check):

===  ===========================================  ==========================================================
id   mutation                                     caught by
===  ===========================================  ==========================================================
a    plant.py: ``+ p.Zw * u * w`` -> ``-``        test_model.py::test_vertical_derivatives_by_hand,
                                                  test_model.py::test_nominal_linearization_matches_paper[vertical],
                                                  test_model.py::test_vertices_match_paper[vertical],
                                                  test_model.py::test_identification_reproduces_printed_values,
                                                  test_closed_loop.py::test_depth_steps_settle_with_the_proposed_gain
                                                  and 5 more closed-loop tests
b    controllers.py ``StateFeedback_``:           test_controllers.py::test_state_feedback_is_minus_K_times_the_error
     u = +K (x - x_ref)                           (both planes), test_controllers.py::test_state_feedback_batch_and_validation,
                                                  test_closed_loop.py::test_an_unstable_loop_raises_instead_of_returning
                                                  and 14 more closed-loop tests
c    guidance.py ``desired_yaw_rate``:            test_guidance.py::test_desired_yaw_rate_wraps_the_error,
     psi_E = wrap(psi_D - psi)                    test_guidance.py::test_heading_error_is_wrapped,
                                                  test_guidance.py::test_heading_rate_feedforward_is_added,
                                                  test_closed_loop.py::test_yaw_steps_settle and 12 more
d    linearization.py ``VERTEX_ORDER``: first     test_model.py::test_vertices_match_paper[vertical],
     two vertical vertices swapped                test_model.py::test_identification_reproduces_printed_values
e    metrics.py settling time: last sample        test_robustness.py::test_step_settling_time_is_the_first_sample_inside_the_band_for_good +
     outside the band instead of the first        (it survived the first run: the closed-loop tests' tolerances
     inside for good                              exceed one sample); since the metrics rewrite also
                                                  test_metrics.py::test_band_settling_time_is_the_first_sample_after_the_last_exit
                                                  and 2 more test_metrics.py tests
f    synthesis.py ``design_robust_gain``: Drake   test_synthesis.py::test_design_path_runs_on_the_named_stack +,
     and cvxpy solvers swapped                    test_synthesis.py::test_program_is_the_design (8 cases) +,
                                                  test_synthesis.py::test_objective_equal_across_stacks (4) +,
                                                  test_synthesis.py::test_failed_certificate_is_never_returned,
                                                  test_synthesis.py::test_csdp_matches_clarabel
g    kernel_helpers.py ``minimum`` without        test_kernels.py::test_every_kind_the_emitter_knows_gives_numpys_bits,
     numpy's NaN rule                             test_kernels.py::test_the_fig9_loops_kernel_is_the_numpy_path_bit_for_bit
                                                  (both controllers)
h    missions.py: RK3's third stage at            test_missions.py::test_our_integrator_agrees_with_drakes_within_the_
     x + h k2 instead of x + h (2 k2 - k1)        integration_error + (9 of its 20 cases), test_missions.py::test_plain_
                                                  python_and_machine_code_integrate_a_linear_system_alike_and_near_its_
                                                  exact_solution + (all 3)
i    kernels.py: numba's cache files used         test_kernel_cache.py::test_a_damaged_entry_is_compiled_again_with_one_
     without checking their digest                warning + (the 8 damages of numba's files and the digest),
                                                  test_kernel_cache.py::test_in_new_processes_the_warning_is_one_line_on_
                                                  stderr_and_the_run_succeeds +
j    missions.py: room for floor(end / period)    test_missions.py::test_the_last_sample_lands_on_the_end_where_end_over_
     + 1 samples (one too few)                    period_rounds_down + (the pytest process then aborts: the machine code
                                                  wrote past the arrays)
===  ===========================================  ==========================================================

Mutation e has two anchors (the settling-time code of ``aurv_drake.loops.metrics``
before and after its rewrite into ``_settle``); exactly one must match.

Every run (the baseline and each mutation) gets its own empty kernel cache (``AURV_DRAKE_CACHE``):
no mutated machine code reaches the user's cache, and no run loads kernels another run compiled.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IGNORED = (".git", ".venv", "report", "__pycache__", ".pytest_cache", "*.egg-info", ".hypothesis")


@dataclass(frozen=True)
class Mutation:
    """One deliberate fault: replace ``anchor`` by ``replacement`` in ``path`` (exactly once).

    ``alternatives`` are further (anchor, replacement) pairs for a target that
    is being rewritten: exactly one of all the anchors must occur, exactly once.
    """

    key: str
    description: str
    path: str
    anchor: str
    replacement: str
    tests: tuple[str, ...]  # the relevant test files
    alternatives: tuple[tuple[str, str], ...] = ()


MUTATIONS = (
    Mutation("a", "plant: sign of the Z_w u w term flipped", "aurv_drake/model/plant.py",
             "+ p.Zw * u * w", "- p.Zw * u * w",
             ("tests/test_model.py", "tests/test_closed_loop.py")),
    Mutation("b", "state feedback: u = +K (x - x_ref) instead of -K (x - x_ref)", "aurv_drake/model/controllers.py",
             "command = command - K[i] * (state[i] - reference[i])",
             "command = command + K[i] * (state[i] - reference[i])",
             ("tests/test_controllers.py", "tests/test_closed_loop.py")),
    Mutation("c", "yaw law: psi_E = wrap(psi_D - psi) instead of wrap(psi - psi_D)", "aurv_drake/model/guidance.py",
             "heading_error = ops.wrap_angle(heading - desired_heading)",
             "heading_error = ops.wrap_angle(desired_heading - heading)",
             ("tests/test_guidance.py", "tests/test_closed_loop.py")),
    Mutation("d", "vertex order: the first two vertical vertices swapped", "aurv_drake/design/linearization.py",
             '"vertical": ((+1, -1), (+1, +1), (-1, -1), (-1, +1)),',
             '"vertical": ((+1, +1), (+1, -1), (-1, -1), (-1, +1)),',
             ("tests/test_model.py", "tests/test_synthesis.py")),
    Mutation("e", "settling time: off by one sample (last sample outside the band, not the first inside)",
             "aurv_drake/loops/metrics.py",
             "result.append(float(times[outside[-1] + 1] - start))",
             "result.append(float(times[outside[-1]] - start))",
             ("tests/test_metrics.py", "tests/test_robustness.py"),
             alternatives=(("settled = times[np.minimum(last + 1, times.size - 1)] - start",
                            "settled = times[np.minimum(last, times.size - 1)] - start"),)),
    Mutation("f", "design_robust_gain: the Drake and cvxpy back ends silently swapped", "aurv_drake/design/synthesis.py",
             'solve = solve_drake if backend == "drake" else solve_cvxpy',
             'solve = solve_cvxpy if backend == "drake" else solve_drake',
             ("tests/test_synthesis.py",)),
    Mutation("g", "kernel helpers: minimum without numpy's NaN rule", "aurv_drake/fast/kernel_helpers.py",
             "return a if a < b or a != a else b",
             "return a if a < b else b",
             ("tests/test_kernels.py",)),
    Mutation("h", "mission integrator: RK3's third stage at x + h k2 instead of x + h (2 k2 - k1)",
             "aurv_drake/fast/missions.py",
             "stage[i] = x[i] + step * (2.0 * k2[i] - k1[i])",
             "stage[i] = x[i] + step * k2[i]",
             ("tests/test_missions.py",)),
    Mutation("i", "kernel cache: numba's files used without checking their digest", "aurv_drake/fast/kernels.py",
             "if recorded != _digest(files):",
             "if False and recorded != _digest(files):",
             ("tests/test_kernel_cache.py",)),
    Mutation("j", "mission arrays: room for floor(end / period) + 1 samples, one too few",
             "aurv_drake/fast/missions.py",
             "capacity = int(math.floor(ends[-1] / sample_period_s)) + 2",
             "capacity = int(math.floor(ends[-1] / sample_period_s)) + 1",
             ("tests/test_missions.py",)),
    Mutation("k", "template_system: only the float instantiation made at definition",
             "aurv_drake/model/leaf.py",
             "for T in SystemScalarConverter.SupportedScalars:",
             "for T in SystemScalarConverter.SupportedScalars[:1]:",
             ("tests/test_leaf.py",)),
)


class AnchorError(RuntimeError):
    """The text a mutation replaces is not in the file exactly once."""


def copy_tree(destination: Path) -> Path:
    """Copy the repository (without .git, .venv, report) to ``destination / "repo"``."""
    target = destination / "repo"
    shutil.copytree(ROOT, target, ignore=shutil.ignore_patterns(*IGNORED))
    return target


def apply(mutation: Mutation, tree: Path) -> tuple[str, str]:
    """Apply one substitution in ``tree``; raise :class:`AnchorError` unless the anchor occurs once."""
    path = tree / mutation.path
    text = path.read_text()
    pairs = ((mutation.anchor, mutation.replacement),) + mutation.alternatives
    counts = [text.count(anchor) for anchor, _ in pairs]
    if sorted(counts) != [0] * (len(pairs) - 1) + [1]:
        found = ", ".join(f"{anchor!r}: {count}" for (anchor, _), count in zip(pairs, counts))
        raise AnchorError(f"mutation {mutation.key} ({mutation.description}): in {mutation.path} exactly one "
                          f"anchor must occur exactly once, found {found}; update the anchor")
    anchor, replacement = pairs[counts.index(1)]
    path.write_text(text.replace(anchor, replacement))
    return anchor, replacement


def _environment(tree: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tree)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env["AURV_DRAKE_CACHE"] = str(tree.parent / "kernel-cache")      # module docstring: a cache per run
    return env


def check_imports_from(tree: Path) -> None:
    """Fail loudly unless ``aurv_drake`` (and ``study``) import from the scratch copy."""
    code = "import aurv_drake, study.benchmark; print(aurv_drake.__file__); print(study.benchmark.__file__)"
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env=_environment(tree), capture_output=True,
                         text=True, check=True).stdout.split()
    for name in out:
        if not Path(name).resolve().is_relative_to(tree.resolve()):
            raise RuntimeError(f"{name} is not in the scratch copy {tree}: the mutations would not be tested")


def run_pytest(tree: Path, tests: tuple[str, ...]) -> tuple[set[str], set[str], str]:
    """Run pytest on ``tests`` in ``tree``; return (failed node ids, passed node ids, summary line)."""
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--tb=no", "-rA", *tests]
    result = subprocess.run(command, cwd=tree, env=_environment(tree), capture_output=True, text=True)
    failed = set(re.findall(r"^(?:FAILED|ERROR) (\S+)", result.stdout, flags=re.MULTILINE))
    passed = set(re.findall(r"^PASSED (\S+)", result.stdout, flags=re.MULTILINE))
    lines = [line for line in result.stdout.splitlines() if line.strip()]
    summary = lines[-1] if lines else result.stderr[-500:]
    if result.returncode not in (0, 1):  # 2: interrupted/collection error, 3-5: internal/usage/no tests
        failed.add(f"<pytest exit code {result.returncode}: {summary}>")
    return failed, passed, summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", action="store_true", help="run the whole suite for every mutation")
    parser.add_argument("--only", action="append", default=[], help="mutation ids to run (default: all)")
    args = parser.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or m.key in args.only]
    if not chosen:
        parser.error(f"no mutation among {args.only}; ids are {[m.key for m in MUTATIONS]}")
    with tempfile.TemporaryDirectory(prefix="aurv-mutation-") as scratch:
        base = copy_tree(Path(scratch) / "baseline")
        check_imports_from(base)
        applied = {}
        for mutation in chosen:  # every anchor is checked before anything runs
            applied[mutation.key] = apply(mutation, copy_tree(Path(scratch) / f"probe-{mutation.key}"))
        files = sorted({f for m in chosen for f in m.tests}) if not args.suite else ["tests"]
        print(f"baseline: {' '.join(files)}", flush=True)
        base_failed, _, summary = run_pytest(base, tuple(files))
        print(f"  {summary}")
        for name in sorted(base_failed):
            print(f"  fails without any mutation (not counted): {name}")
        survivors = []
        for mutation in chosen:
            tree = Path(scratch) / f"probe-{mutation.key}" / "repo"
            check_imports_from(tree)
            tests = ("tests",) if args.suite else mutation.tests
            failed, _, summary = run_pytest(tree, tests)
            caught = sorted(failed - base_failed)
            anchor, replacement = applied[mutation.key]
            print(f"\n[{mutation.key}] {mutation.description}\n  {mutation.path}: {anchor!r} -> "
                  f"{replacement!r}\n  {summary}")
            if caught:
                for name in caught:
                    print(f"  caught by {name}")
            else:
                survivors.append(mutation.key)
                print("  SURVIVED: no test that passes without the mutation fails with it")
        print("\nall mutations caught" if not survivors else f"\nsurvivors: {', '.join(survivors)}")
    return 1 if survivors else 0


if __name__ == "__main__":
    raise SystemExit(main())
