"""The findings summary at the top of the report, generated from ``results.json``.

Every number in it is read from the results of the run (or, for the failure cost of the tuning
objective, from :data:`study.paper.tune_anfsmc.FAILURE_COST`); nothing is typed in, so a change of the
study changes the summary with it.  Every number goes through one format, :func:`fmt` (engineering
notation with units: ``0.884 m``, ``2.44 mm``, ``151 nm``, ``3100``, ``29.3 × 10⁻⁶``).  The section reads in
three layers (:func:`study.report.sections.findings_html`), for a reader with a few minutes:

* :func:`bottom_line` (``id="bottom-line"``), at most three sentences: what works, what the printed
  design gets wrong, which comparisons hold;
* :func:`key_findings`, one short paragraph each (the bottom line and these stay under 400 words):
  ``verdicts`` (counts per headline class of :data:`study.paper.sensitivity.HEADLINE_CLASSES`, k of N
  where it is neither all nor none), ``what decides the verdicts`` (the choices of the grid, by the number
  of claims they flip), ``audit of the printed gains``, ``corrected laws``, ``robustness`` and, where the
  results show one, ``tuning caveat``;
* :func:`findings`, the full paragraphs behind an "All findings" disclosure.

:func:`findings` returns a list of ``{"topic", "text"}`` paragraphs (plain text with Unicode; the renderer
escapes it), in order:

1. ``verdicts`` -- the claims per headline class over the sensitivity grid with k of N, and the
   verdicts at each condition's base point;
2. ``what decides the verdicts`` -- the choices of the grid that flip verdicts (actuator, saturation,
   outer gains, tuning seed, the condition), with the claims they flip;
3. ``actuators`` -- what the two study conditions (ideal fins vs a servo) change, for the verdicts and
   for the printed gain's runs;
4. ``tuning`` -- the equal budget and what it bought each controller;
5. ``the dropped ψ̇_D term and the trim`` -- the paper's laws against the corrected laws on the Fig. 9
   circle, and the claims the correction turns; before it ``the Fig. 8 divergence``
   (:func:`study.paper.fig8_diagnosis.diagnosis_sentence`), after it ``what the corrected laws' exact
   zeros depend on`` -- the same laws on a plant off their nominal model (:mod:`study.paper.model_error`),
   in the Monte Carlo and under disturbances;
6. ``audit of the printed gains`` -- P, K and the stability margins of the printed design;
7. ``printed gain on the circle`` -- the printed K over the yaw-gain window;
8. ``robustness beyond ±p %`` -- the Monte Carlo, the ANFSMC offset and the uncertainty sweep.

A paragraph whose inputs are absent from ``results`` is left out.
"""

from __future__ import annotations

import math
from collections import Counter
from decimal import Decimal
from typing import Mapping, Sequence

from study.paper.claims import VERDICTS
from study.paper.fig8_diagnosis import diagnosis_sentence
from study.paper.sensitivity import HEADLINE_CLASSES
from study.paper.tune_anfsmc import FAILURE_COST
from study.report.base import condition_names
from study.report.format import ROUND_OFF_LEVEL
from study.report.labels import label
from study.report.robustness import PREDICTION_TOLERANCE, SAME_IN_EVERY_DRAW, anfsmc_offset_facts, sweep_facts

__all__ = ["findings", "key_findings", "bottom_line", "fmt", "claim_name"]

_CONTROLLER = {"proposed": "our robust gain", "proposed_corrected": "the corrected laws",
               "paper_gain": "the printed gain", "anfsmc": "ANFSMC", "lqr": "the nominal LQR"}


#: SI prefixes by power of ten (engineering notation: powers that are multiples of 3).
_PREFIXES = {-15: "f", -12: "p", -9: "n", -6: "µ", -3: "m", 3: "k", 6: "M", 9: "G"}
#: Units an SI prefix goes in front of; other units (1/s, %, none) take "× 10ⁿ" instead.
_PREFIXED_UNITS = ("m", "s", "rad", "rad/s", "m/s")
#: Magnitudes printed as plain decimals ("0.0612 m", "3100"); outside, engineering notation.
_PLAIN_RANGE = (Decimal("0.01"), Decimal("10000"))
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def _decimal_text(value: Decimal) -> str:
    text = format(value, "f")
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return text.replace("-", "−")


def fmt(value, unit: str = "", digits: int = 3, round_off: bool = False) -> str:
    """The one number format of the findings: ``digits`` significant digits, then ``unit``.

    Plain decimals for magnitudes from 0.01 to 10 000 (``"0.884 m"``, ``"3100"``, ``"99.96 %"``);
    outside that range engineering notation, as an SI prefix on the units that take one (``"2.44 mm"``,
    ``"151 nm"``, ``"12.3 µrad/s"``), else as ``× 10ⁿ`` with n a multiple of 3 (``"29.3 × 10⁻⁶"``,
    ``"2.31 × 10⁻³ 1/s"``).  Never ``1e-06`` style.  ``"—"`` for None, ``"∞"`` for inf, yes/no for a bool.
    With ``round_off`` a metric of magnitude below :data:`study.report.format.ROUND_OFF_LEVEL` (not zero)
    is floating-point round-off of an exact zero and prints as ``"0 m (round-off)"``, as in the tables.
    """
    tail = f" {unit}" if unit else ""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    value = float(value)
    if math.isnan(value):
        return "—"
    if math.isinf(value):
        return ("∞" if value > 0 else "−∞") + tail
    if value == 0:
        return "0" + tail
    if round_off and abs(value) < ROUND_OFF_LEVEL:
        return "0" + tail + " (round-off)"
    rounded = Decimal(f"{value:.{digits - 1}e}")           # digits significant digits, exactly
    if _PLAIN_RANGE[0] <= abs(rounded) < _PLAIN_RANGE[1]:
        return _decimal_text(rounded) + tail
    power = 3 * math.floor(rounded.copy_abs().adjusted() / 3)
    mantissa = _decimal_text(rounded.scaleb(-power))
    if unit in _PREFIXED_UNITS and power in _PREFIXES:
        return f"{mantissa} {_PREFIXES[power]}{unit}"
    return f"{mantissa} × 10{str(power).translate(_SUPERSCRIPT)}" + tail


def _values(values, unit: str = "", digits: int = 3) -> str:
    """A list of numbers in one unit: ``"0.5, 1, 1.5 1/s"``."""
    return ", ".join(fmt(v, digits=digits) for v in values) + (f" {unit}" if unit else "")


def claim_name(claim: Mapping) -> str:
    """A short name of a claim: its figure and the rest of its id (``"Fig. 5 robust vertices"``)."""
    identifier = str(claim.get("id", ""))
    figure = str(claim.get("figure", ""))
    head, _, rest = identifier.partition("_")
    words = rest.replace("_", " ")
    if head.startswith("fig"):
        return f"Fig. {figure or head[3:]} {words}".strip()
    return f"{head} ({words})" if words else head


def _names(claims: Sequence[Mapping]) -> str:
    return ", ".join(claim_name(c) for c in claims) if claims else "none"


def _metric(results: Mapping, condition: str, scenario: str, controller: str, key: str):
    entry = (((results.get("scenarios") or {}).get(condition) or {}).get(scenario) or {}).get(controller) or {}
    if entry.get("failed"):
        return "failed"
    return entry.get(key)


def _run_text(value, unit: str) -> str:
    """A metric of a run in ``unit`` (round-off printed as such), or "the run fails"."""
    if value == "failed":
        return "the run fails"
    return fmt(value, unit, round_off=True)


def _base_verdict(claim: Mapping, condition: str, subject: str):
    return ((((claim.get("conditions") or {}).get(condition) or {}).get("verdicts")) or {}).get(subject)


def _grid_count(entry: Mapping) -> str:
    points = entry.get("points")
    return f"{int(round(entry.get('fraction_reproduced', 0.0) * points))} of {points}" if points else "—"


# ----------------------------------------------------------------------
def _headline_class(claim: Mapping, subject: str) -> str:
    return ((claim.get("sensitivity") or {}).get(subject) or {}).get("headline_class") or "not evaluated"


def _verdicts(results: Mapping, claims: Sequence[Mapping], conditions: Sequence[str], subject: str) -> list[dict]:
    points = (results.get("sensitivity") or {}).get("grid") or []
    by_class: dict[str, list] = {}
    for claim in claims:
        by_class.setdefault(_headline_class(claim, subject), []).append(claim)
    order = [k for k in HEADLINE_CLASSES if k in by_class] + [k for k in by_class if k not in HEADLINE_CLASSES]
    classes = "; ".join(
        f"{len(by_class[k])} {k} (" + ", ".join(
            f"{claim_name(c)}" + ("" if k == "not testable as set up" else
                                  f" {_grid_count((c.get('sensitivity') or {}).get(subject) or {})}")
            for c in by_class[k]) + ")" for k in order)
    per_condition = []
    for condition in conditions:
        counts = Counter(_base_verdict(c, condition, subject) for c in claims)
        per_condition.append(f"at the {condition} condition's base point "
                             + ", ".join(f"{counts[v]} {v}" for v in VERDICTS if counts.get(v)))
    text = (f"Of the {len(claims)} claims tested ({sum(bool(c.get('ours')) for c in claims)} of them on our variant "
            f"of a set-up the paper's cannot test), for {_CONTROLLER.get(subject, subject)}, over the "
            f"{len(points)} points of the sensitivity grid (k of {len(points)}: points where the claim is "
            f"reproduced): " + classes + ". " + "; ".join(per_condition).capitalize() + ".")
    return [{"topic": "verdicts", "text": text}]


#: The bottom line names the comparisons that hold (or fail) only when there are at most this many.
_NAMED_AT_MOST = 3


def bottom_line(results: Mapping) -> str:
    """The report's bottom line, three sentences: what works, what the printed design gets wrong, which
    comparisons with ANFSMC hold (named when there are at most three of a kind).

    Every number and name is read from ``results``; "" when the claims are absent.
    """
    claims = results.get("claims") or []
    if not claims:
        return ""
    subjects = (results.get("sensitivity") or {}).get("subjects") or ["proposed"]
    subject = subjects[0]
    points = len((results.get("sensitivity") or {}).get("grid") or [])
    testable = [c for c in claims if not c.get("untestable")]
    comparative = [c for c in testable if any("ANFSMC" in str(check.get("check", "")) for check in c.get("checks") or [])]
    own = [c for c in testable if c not in comparative]
    strong = ("reproduced (robust)", "mostly reproduced")
    holding = [c for c in comparative if _headline_class(c, subject) in strong]
    failing = [c for c in comparative if _headline_class(c, subject) in ("not reproduced (robust)", "rarely reproduced")]
    works = [c for c in own if _headline_class(c, subject) in strong]
    wrong = _printed_faults(results)
    verb = "works" if own and 3 * len(works) >= 2 * len(own) else "works only in part"

    def named(items: Sequence[Mapping]) -> str:
        return f" ({_names(items)})" if items and len(items) <= _NAMED_AT_MOST else ""

    return (f"The paper's method {verb}: our re-derived robust gain reproduces {len(works)} of the {len(own)} claims "
            f"that need no comparison on at least two thirds of the {points}-point grid. "
            + (f"The printed design does not: {' and '.join(wrong)}. " if wrong else
               "The printed design passes our audit. ")
            + f"Of the {len(comparative)} comparisons with ANFSMC (equal tuning effort), {len(holding)} "
            f"{'holds' if len(holding) == 1 else 'hold'} on at least two thirds of the grid{named(holding)} "
            f"and {len(failing)} on under a third{named(failing)}.")


def _printed_faults(results: Mapping) -> list[str]:
    """What the audit finds wrong with the printed horizontal design (P not positive definite, K unstable)."""
    horizontal, _ = _printed_design(results)
    eig = horizontal.get("P_eigenvalues") or []
    nominal = (horizontal.get("closed_loop_max_real") or {}).get("nominal")
    wrong = []
    if eig and min(eig) <= 0:
        wrong.append("its horizontal P is not positive definite")
    if nominal is not None and nominal > 0:
        wrong.append("its K leaves the sway-yaw loop unstable")
    return wrong


# ----------------------------------------------------------------------
# The key findings: one short paragraph per topic, counts rather than lists
def key_findings(results: Mapping) -> list[dict]:
    """The short paragraphs ``{"topic", "text"}`` shown under the bottom line (module docstring).

    Together with :func:`bottom_line` they stay under 400 words: counts instead of lists of claims, one
    sentence for the audit, the corrected laws, the robustness study and the tuning caveat.  Every number is
    read from ``results``; a paragraph whose inputs are absent is left out.
    """
    claims = results.get("claims") or []
    conditions = condition_names(results)
    subject = ((results.get("sensitivity") or {}).get("subjects") or ["proposed"])[0]
    paragraphs: list[dict] = []
    if claims:
        paragraphs += _key_verdicts(results, claims, subject)
        paragraphs += _key_deciders(claims, subject)
    paragraphs += _key_audit(results)
    paragraphs += _key_corrected(results, claims, conditions)
    paragraphs += _key_robustness(results)
    paragraphs += _key_caveat(results, conditions)
    return paragraphs


def _reproduced_points(claim: Mapping, subject: str, points: int):
    entry = (claim.get("sensitivity") or {}).get(subject) or {}
    if entry.get("reproduced_points") is not None:
        return int(entry["reproduced_points"])
    if entry.get("fraction_reproduced") is not None and points:
        return int(round(entry["fraction_reproduced"] * points))
    return None


def _key_verdicts(results: Mapping, claims: Sequence[Mapping], subject: str) -> list[dict]:
    points = len((results.get("sensitivity") or {}).get("grid") or [])
    by_class: dict[str, list] = {}
    for claim in claims:
        by_class.setdefault(_headline_class(claim, subject), []).append(claim)
    order = [k for k in HEADLINE_CLASSES if k in by_class] + [k for k in by_class if k not in HEADLINE_CLASSES]
    classes = []
    for name in order:
        ks = sorted({k for k in (_reproduced_points(c, subject, points) for c in by_class[name]) if k is not None})
        span = ""
        if points and ks and any(0 < k < points for k in ks):     # k of N where it is neither all nor none
            span = f" ({ks[0]} of {points})" if len(ks) == 1 else f" ({ks[0]}–{ks[-1]} of {points})"
        classes.append(f"{len(by_class[name])} {name}{span}")
    text = (f"The {len(claims)} claims for {_CONTROLLER.get(subject, subject)} over the {points}-point grid "
            f"(k of {points} points reproduced): " + "; ".join(classes) + ".")
    return [{"topic": "verdicts", "text": text}]


def _key_deciders(claims: Sequence[Mapping], subject: str) -> list[dict]:
    counts: Counter = Counter()
    unflipped = 0
    for claim in claims:
        choices = ((claim.get("sensitivity") or {}).get(subject) or {}).get("flipping_choices")
        if choices is None:
            choices = claim.get("flipping_choices") or []
        counts.update(set(choices))
        unflipped += not choices
    if not counts:
        return [{"topic": "what decides the verdicts", "text": (
            f"No choice of the sensitivity grid changes any verdict for {_CONTROLLER.get(subject, subject)}.")}]
    ranked = sorted(counts.items(), key=lambda item: (-item[1], item[0]))
    text = (f"Claims (of {len(claims)}) whose verdict each choice of the grid flips: "
            + ", ".join(f"{choice} {n}" for choice, n in ranked) + f"; no choice flips {unflipped}.")
    return [{"topic": "what decides the verdicts", "text": text}]


def _printed_design(results: Mapping) -> tuple[Mapping, Mapping]:
    """The audit of the printed design per plane: ``(horizontal, vertical)`` of results.json synthesis."""
    synthesis = results.get("synthesis") or {}
    return tuple((synthesis.get(plane) or {}).get("paper") or {} for plane in ("horizontal", "vertical"))


def _key_audit(results: Mapping) -> list[dict]:
    horizontal, vertical = _printed_design(results)
    if not (horizontal and vertical):
        return []
    eig = horizontal.get("P_eigenvalues") or []
    nominal = (horizontal.get("closed_loop_max_real") or {}).get("nominal")
    cascade = (horizontal.get("cascade_stable_K_psi_range") or [None])[0]
    unstable = nominal is not None and nominal > 0
    text = (f"The printed horizontal P is {'' if eig and min(eig) > 0 else 'not '}positive definite and its K "
            f"{'leaves the sway-yaw loop unstable' if unstable else 'keeps the sway-yaw loop stable'} "
            f"(largest real part {fmt(nominal, '1/s')})"
            + (f" unless the yaw cascade has K_ψ > {fmt(cascade, '1/s')}" if unstable and cascade is not None else "")
            + f"; the printed vertical P is {'' if vertical.get('common_lyapunov') else 'not '}a common Lyapunov "
            "matrix of its K at every vertex.")
    return [{"topic": "audit of the printed gains", "text": text}]


def _key_corrected(results: Mapping, claims: Sequence[Mapping], conditions: Sequence[str]) -> list[dict]:
    circle = "fig9_circle_3d"
    offsets = []
    for condition in conditions:
        paper_laws = _metric(results, condition, circle, "proposed", "final_cross_track_error_m")
        corrected = _metric(results, condition, circle, "proposed_corrected", "final_cross_track_error_m")
        if paper_laws is not None or corrected is not None:
            offsets.append(f"{condition}: {_run_text(paper_laws, 'm')} → {_run_text(corrected, 'm')}")
    if not offsets:
        return []
    better, worse = [], []
    for condition in conditions:
        gained = sum(_base_verdict(c, condition, "proposed_corrected") == "reproduced"
                     and _base_verdict(c, condition, "proposed") != "reproduced" for c in claims)
        lost = sum(_base_verdict(c, condition, "proposed") == "reproduced"
                   and _base_verdict(c, condition, "proposed_corrected") != "reproduced" for c in claims)
        better.append(f"{gained} ({condition})")
        worse.append(f"{lost} ({condition})")
    text = ("The corrected laws (ψ̇_D restored in the yaw law, a trim feed-forward) remove the steady offset of the "
            "paper's laws on the Fig. 9 circle (final cross-track, " + "; ".join(offsets) + ")")
    if claims:
        text += (" and turn " + " and ".join(better) + " claims to reproduced at the base points"
                 + (" (losing " + " and ".join(worse) + ")" if any(not w.startswith("0 ") for w in worse)
                    else ""))
    worst, failed = _model_error_worst(results)
    if failed:
        text += ", but only on their nominal model: off it a run fails"
    elif worst is not None:
        text += (", but only on their nominal model: off it the cross-track RMS reaches "
                 + fmt(worst, "m", round_off=True))
    return [{"topic": "corrected laws", "text": text + "."}]


def _model_error_worst(results: Mapping):
    """The largest cross-track RMS of the corrected laws on a plant off their model, and whether a run failed."""
    worst, failed = None, False
    for case in (results.get("model_error") or {}).get("cases") or []:
        run = (case.get("controllers") or {}).get("proposed_corrected") or {}
        if run.get("failed"):
            failed = True
        elif run.get("cross_track_rms_after_transient_m") is not None:
            worst = max(worst or 0.0, run["cross_track_rms_after_transient_m"])
    return worst, failed


def _key_robustness(results: Mapping) -> list[dict]:
    section = results.get("robustness") or {}
    monte_carlo = section.get("monte_carlo") or {}
    cases = [c for c in monte_carlo.get("cases") or [] if isinstance(c, Mapping)]
    level = _smallest_level(cases)
    if level is None:
        return []
    shortfalls = []
    for case in cases:
        if case.get("p_percent") != level:
            continue
        short = [f"{_CONTROLLER.get(controller, controller)} "
                 f"{fmt(100 * stats['success_fraction'], '%')}"
                 for controller, stats in (case.get("controllers") or {}).items()
                 if stats.get("success_fraction") is not None and stats["success_fraction"] < 1]
        if short:
            shortfalls.append(", ".join(short) + f" of the draws on the {label(case.get('mission', ''))}")
    text = (f"Over {fmt(monte_carlo.get('n'))} draws of every hydrodynamic coefficient within ±{fmt(level, '%')}, "
            + ("every controller completes every mission in every draw" if not shortfalls else
               "every controller completes every mission in every draw, except: " + "; ".join(shortfalls)
               + " succeed"))
    margins = {plane: (section_.get("max_uncertainty_percent"), section_.get("uncertainty_search_capped"))
               for plane, section_ in (results.get("synthesis") or {}).items()
               if isinstance(section_, Mapping) and section_.get("max_uncertainty_percent") is not None}
    if margins:
        values = {m for m, _ in margins.values()}
        capped = any(c for _, c in margins.values())
        where = (f"±{fmt(next(iter(values)), '%', 4)} of every plane's added masses" if len(values) == 1 else
                 ", ".join(f"±{fmt(m, '%', 4)} ({plane})" for plane, (m, _) in margins.items())
                 + " of the added masses")
        text += (f"; our LMI design stays feasible up to {where}"
                 + (" (at least: the search stops there)" if capped else ""))
    return [{"topic": "robustness", "text": text + "."}]


def _key_caveat(results: Mapping, conditions: Sequence[str]) -> list[dict]:
    """The tuning caveat, if the results show one: loops tuning could not keep alive, and a Fig. 8 outcome
    its tuning decides."""
    tuning = results.get("tuning") or {}
    diverged: dict[tuple, list] = {}
    for condition in conditions:
        for controller, entry in (tuning.get(condition) or {}).items():
            if not isinstance(entry, Mapping):
                continue
            for plane, value in (entry.get("objective_per_plane") or {}).items():
                if value is not None and value >= FAILURE_COST:
                    diverged.setdefault((controller, plane), []).append(condition)
    parts = []
    for (controller, plane), where in diverged.items():
        scope = "every condition" if len(where) == len(conditions) > 1 else " and ".join(where)
        parts.append(f"tuning could not keep {_CONTROLLER.get(controller, controller)}'s {plane} loop alive on "
                     f"every training run (J ≥ {fmt(FAILURE_COST)}, {scope})")
    diagnosis = results.get("fig8_diagnosis") or {}
    completes = (diagnosis.get("explanation") or {}).get("completes") or {}
    runs = diagnosis.get("conditions") or {}
    if (diagnosis.get("explanation") or {}).get("decided_by") == "tuning" and completes:
        outcomes = [f"{name}-tuned" + (f" K_ψ = {fmt((runs.get(name) or {}).get('heading_gain_per_s'), '1/s')}"
                                       if (runs.get(name) or {}).get("heading_gain_per_s") is not None else "")
                    + f" {'completes' if (completes[name] or {}).get('ideal') else 'aborts'}" for name in completes]
        parts.append(f"the tuning, not the servo, decides our gain's Fig. 8 run ({', '.join(outcomes)} behind "
                     "either actuator)")
    if not parts:
        return []
    text = "; ".join(parts)
    return [{"topic": "tuning caveat", "text": text[:1].upper() + text[1:] + "."}]


def _deciders(claims: Sequence[Mapping], subject: str) -> list[dict]:
    by_choice: dict[str, list] = {}
    for claim in claims:
        for choice in claim.get("flipping_choices") or []:
            by_choice.setdefault(choice, []).append(claim)
    if not by_choice:
        return [{"topic": "what decides the verdicts", "text": (
            f"No choice of the sensitivity grid changes any verdict for {_CONTROLLER.get(subject, subject)}.")}]
    ranked = sorted(by_choice.items(), key=lambda item: -len(item[1]))
    text = ("The choices of the grid that change a verdict, with the claims they change: "
            + "; ".join(f"{choice} ({len(items)}: {_names(items)})" for choice, items in ranked) + ".")
    return [{"topic": "what decides the verdicts", "text": text}]


def _actuators(results: Mapping, claims: Sequence[Mapping], conditions: Sequence[str]) -> list[dict]:
    if len(conditions) < 2:
        return []
    descriptions = results.get("conditions") or {}
    first, second = conditions[0], conditions[1]
    parts = []
    for condition in (first, second):
        fins = (descriptions.get(condition) or {}).get("fins_text")
        if fins:
            parts.append(f"{condition}: {fins}")
    text = ("The two study conditions differ in the fin actuator (" + "; ".join(parts) + ") and are tuned "
            "separately. "
            if parts else "")
    unchanged = []
    for subject in ("proposed", "proposed_corrected", "paper_gain"):
        changed = [c for c in claims if _base_verdict(c, first, subject) is not None
                   and _base_verdict(c, first, subject) != _base_verdict(c, second, subject)]
        if not any(_base_verdict(c, first, subject) is not None for c in claims):
            continue
        if changed:
            text += (f"For {_CONTROLLER[subject]} the {second} condition changes {len(changed)} verdicts ("
                     + ", ".join(f"{claim_name(c)}: {_base_verdict(c, first, subject)} → "
                                 f"{_base_verdict(c, second, subject)}" for c in changed) + "). ")
        else:
            unchanged.append(_CONTROLLER[subject])
    if unchanged:
        text += f"No verdict changes between the conditions for {', '.join(unchanged)}. "
    failures = []
    for condition in conditions:
        by_scenario = (results.get("scenarios") or {}).get(condition) or {}
        failed = [f"{_CONTROLLER.get(controller, controller)} on the {label(scenario)}"
                  for scenario, runs in by_scenario.items() for controller, metrics in (runs or {}).items()
                  if isinstance(metrics, Mapping) and metrics.get("failed")]
        total = sum(len(runs or {}) for runs in by_scenario.values())
        failures.append(f"{condition}: {len(failed)} of {total} runs fail"
                        + (f" ({', '.join(failed)})" if failed else ""))
    text += "Runs of Figs. 5-9 recorded as failed: " + "; ".join(failures) + "."
    return [{"topic": "actuators", "text": text.strip()}]


def _start_objective(entry: Mapping) -> str:
    start = entry.get("start_objective_per_plane") or {}
    return fmt(sum(start.values())) if start else "—"


def _tuning(results: Mapping, conditions: Sequence[str]) -> list[dict]:
    tuning = results.get("tuning") or {}
    budget = tuning.get("_budget") or {}
    rows = []
    diverged = []
    for condition in conditions:
        by_controller = tuning.get(condition) or {}
        entries = {c: e for c, e in by_controller.items() if isinstance(e, Mapping) and "objective" in e}
        if not entries:
            continue
        ratios = {round(n / (e["tuned_parameter_count"][plane] + 1), 9) for e in entries.values()
                  for plane, n in (e.get("evaluations_per_plane") or {}).items()
                  if (e.get("tuned_parameter_count") or {}).get(plane)}
        equal = (f"{fmt(next(iter(ratios)))} × (n + 1) evaluations per plane of n tuned parameters for every "
                 "controller" if len(ratios) == 1 else
                 "unequal effort (" + ", ".join(f"{c} {fmt(e.get('evaluations'))}" for c, e in entries.items()) + ")")
        rows.append(f"{condition} ({equal}): " + ", ".join(
            f"{_CONTROLLER.get(c, c)} J {_start_objective(e)} → "
            f"{fmt(e['objective'])}" for c, e in entries.items()))
        for controller, entry in entries.items():
            for plane, value in (entry.get("objective_per_plane") or {}).items():
                if value is not None and value >= FAILURE_COST:
                    diverged.append(f"{_CONTROLLER.get(controller, controller)}, {plane} plane, {condition} "
                                    f"(J = {fmt(value)})")
    if not rows:
        return []
    text = (f"Every controller is tuned with the same optimizer ({budget.get('optimizer', 'not recorded')}), "
            f"{budget.get('rule', 'budget not recorded')}, the same objective and "
            f"the same training manoeuvres ({budget.get('training', 'not recorded')}). Objective J (smaller is "
            "better, summed over the planes), untuned → tuned: " + "; ".join(rows) + ".")
    if diverged:
        text += (" Tuning could not make these loops survive every training run (J at or above the failure cost "
                 f"{fmt(FAILURE_COST)}): " + "; ".join(diverged) + ".")
    seeds = budget.get("seeds") or []
    if seeds:
        text += f" The tuning seed is one axis of the sensitivity grid ({len(seeds)} seeds)."
    return [{"topic": "tuning", "text": text}]


def _corrected(results: Mapping, claims: Sequence[Mapping], conditions: Sequence[str]) -> list[dict]:
    circle = "fig9_circle_3d"
    parts = []
    for condition in conditions:
        values = {c: (_metric(results, condition, circle, c, "final_cross_track_error_m"),
                      _metric(results, condition, circle, c, "cross_track_rms_after_transient_m"),
                      _metric(results, condition, circle, c, "final_depth_error_m"))
                  for c in ("proposed", "proposed_corrected")}
        if all(v is None for triple in values.values() for v in triple):
            continue
        parts.append(f"{condition}: final cross-track {_run_text(values['proposed'][0], 'm')} with the paper's laws "
                     f"vs {_run_text(values['proposed_corrected'][0], 'm')} corrected (RMS after the transient "
                     f"{_run_text(values['proposed'][1], 'm')} vs {_run_text(values['proposed_corrected'][1], 'm')}), "
                     f"final depth error {_run_text(values['proposed'][2], 'm')} vs "
                     f"{_run_text(values['proposed_corrected'][2], 'm')}")
    if not parts:
        return []
    text = ("The yaw law (29) drops ψ̇_D from (32), and the depth loop has no trim for W − B and z_B·B, so on the "
            "Fig. 9 circle the paper's laws keep a steady offset: " + "; ".join(parts) + ". "
            "The corrected laws use r_D = ψ̇_D − K_ψ ψ_E with ψ̇_D from the guidance, and a trim feed-forward.")
    controllers = results.get("controllers") or {}
    same, gaps = [], []
    for condition in conditions:
        ours = ((controllers.get(condition) or {}).get("proposed") or {}).get("gains")
        corrected = ((controllers.get(condition) or {}).get("proposed_corrected") or {}).get("gains")
        if ours and corrected:
            gap = max(abs(a - b) for plane in ours for a, b in zip(ours[plane], corrected.get(plane) or []))
            gaps.append(gap)
            same.append(f"{condition} {fmt(gap)}")
    if same:
        text += (" Its state-feedback gains differ from ours by max |ΔK| = " + ", ".join(same)
                 + (" (the same K, so the same robust certificate over the polytope)." if max(gaps) == 0 else "."))
    turned = {}
    for condition in conditions:
        better = [c for c in claims if _base_verdict(c, condition, "proposed_corrected") == "reproduced"
                  and _base_verdict(c, condition, "proposed") != "reproduced"]
        worse = [c for c in claims if _base_verdict(c, condition, "proposed") == "reproduced"
                 and _base_verdict(c, condition, "proposed_corrected") != "reproduced"]
        turned[condition] = (better, worse)
    groups: dict = {}
    for condition, (better, worse) in turned.items():
        key = (tuple(c.get("id") for c in better), tuple(c.get("id") for c in worse))
        groups.setdefault(key, ([], better, worse))[0].append(condition)
    for conditions_in_group, better, worse in groups.values():
        where = ("every condition" if len(conditions_in_group) == len(conditions) > 1
                 else "the " + " and ".join(conditions_in_group) + " condition")
        text += (f" Under {where} the corrected laws reproduce {len(better)} claims our gain with the paper's laws "
                 f"does not ({_names(better)})" + (f" and lose {len(worse)} ({_names(worse)})" if worse else "") + ".")
    headlines = Counter(((c.get("sensitivity") or {}).get("proposed_corrected") or {}).get("headline_class")
                        for c in claims)
    headlines.pop(None, None)
    if headlines:
        text += (" Over the sensitivity grid the corrected laws' headlines are: "
                 + ", ".join(f"{n} {h}" for h, n in headlines.most_common()) + ".")
    return [{"topic": "the dropped ψ̇_D term and the trim", "text": text}]


def _audit(results: Mapping) -> list[dict]:
    horizontal, vertical = _printed_design(results)
    if not (horizontal and vertical):
        return []
    eig = horizontal.get("P_eigenvalues") or []
    nominal = (horizontal.get("closed_loop_max_real") or {}).get("nominal")
    cascade = horizontal.get("cascade_stable_K_psi_range") or [None, None]
    text = (f"The printed horizontal P is {'' if eig and min(eig) > 0 else 'not '}positive definite (eigenvalues "
            f"{_values(eig)}), and the printed horizontal K leaves the (v, r) loop "
            f"{'unstable' if nominal is not None and nominal > 0 else 'stable'} (largest real part "
            f"{fmt(nominal, '1/s')} at the nominal model)")
    if cascade[0] is not None:
        text += f"; only the yaw cascade stabilises it, for K_ψ > {fmt(cascade[0], '1/s')}"
    text += (f". The printed vertical P is {'a' if vertical.get('common_lyapunov') else 'not a'} common Lyapunov "
             f"matrix of the printed vertical K at every vertex (largest real part "
             f"{fmt((vertical.get('closed_loop_max_real') or {}).get('nominal'), '1/s')} at the nominal model).")
    recomputed = []
    for plane, audit in (("vertical", vertical), ("horizontal", horizontal)):
        if audit.get("K") and audit.get("K_recomputed"):
            gap = max(abs(a - b) for a, b in zip(audit["K"], audit["K_recomputed"]))
            recomputed.append(f"{plane} {fmt(gap)}")
    if recomputed:
        text += (" K recomputed from the printed P and R (eq. 53) differs from the printed K by at most "
                 + ", ".join(recomputed) + ".")
    margins = []
    for plane in ("vertical", "horizontal"):
        section = (results.get("synthesis") or {}).get(plane) or {}
        if "max_uncertainty_percent" in section:
            printed = section.get("paper_gain_max_uncertainty_percent")
            capped = " (at least: the search stops there)" if section.get("uncertainty_search_capped") else ""
            margin = fmt(section["max_uncertainty_percent"], "%", 4)
            margins.append(f"{plane}: our LMI design is feasible up to ±{margin}"
                           f"{capped}, the printed K's vertex closed loops are "
                           + (f"Hurwitz up to ±{fmt(printed, '%', 4)}" if printed is not None
                              else "Hurwitz at no uncertainty level, not even the nominal model"))
    if margins:
        text += (" Uncertainty margins on the two added-mass coefficients of each plane (the printed gain's is a "
                 "vertex-eigenvalue test, necessary but not a certificate): " + "; ".join(margins) + ".")
    return [{"topic": "audit of the printed gains", "text": text}]


def _printed_gain(results: Mapping, conditions: Sequence[str]) -> list[dict]:
    circle = "fig9_circle_3d"
    parts = []
    for condition in conditions:
        value = _metric(results, condition, circle, "paper_gain", "final_cross_track_error_m")
        if value is not None:
            parts.append(f"{condition}: " + ("the run fails" if value == "failed" else
                                             f"{fmt(value, 'm', round_off=True)} final cross-track"))
    window = (results.get("paper_gain_window") or {}).get("rows") or []
    if not parts and not window:
        return []
    text = ("With its tuned outer gains the printed K on the Fig. 9 circle gives " + "; ".join(parts) + "."
            if parts else "")
    for condition in conditions:
        rows = [r for r in window if r.get("condition") == condition]
        if not rows:
            continue
        ok = [r for r in rows if not r.get("failed")]
        tried = _values([r["heading_gain_per_s"] for r in rows], "1/s")
        if ok:
            best = min(ok, key=lambda r: r["final_cross_track_error_m"])
            text += (f" Over the yaw-gain window under the {condition} condition (K_ψ = {tried}) it follows the "
                     f"circle only for K_ψ = {_values([r['heading_gain_per_s'] for r in ok], '1/s')} (best final "
                     f"cross-track {fmt(best['final_cross_track_error_m'], 'm')} at K_ψ = "
                     f"{fmt(best['heading_gain_per_s'], '1/s')}, largest rudder "
                     f"{fmt(best.get('max_abs_rudder_rad'), 'rad')}).")
        else:
            text += f" Under the {condition} condition it diverges on the circle for every K_ψ tried ({tried})."
    fins = {c: ((results.get("conditions") or {}).get(c) or {}).get("fins") or {} for c in conditions}
    saturations = {f.get("max_angle_rad") for f in fins.values()}
    if len(saturations) == 1 and None not in saturations and len(conditions) > 1:
        text += (f" The fin saturation is ±{fmt(next(iter(saturations)), 'rad')} in every condition, so where the "
                 "conditions differ the servo, not the rudder's travel, decides.")
    return [{"topic": "printed gain on the circle", "text": text.strip()}]


def _robustness(results: Mapping) -> list[dict]:
    """The Monte Carlo at its smallest level (the paper's ±p %) and the two results that looked like bugs."""
    section = results.get("robustness") or {}
    cases = [c for c in (section.get("monte_carlo") or {}).get("cases") or [] if isinstance(c, Mapping)]
    if not cases:
        return []
    level = _smallest_level(cases)
    parts = []
    for case in cases:
        if case.get("p_percent") != level:
            continue
        stats = case.get("controllers") or {}
        shares = ", ".join(f"{_CONTROLLER.get(c, c)} "
                           f"{fmt(100 * s['success_fraction'], '%')}"
                           for c, s in stats.items() if s.get("success_fraction") is not None)
        parts.append(f"{label(case.get('mission', ''))}: {shares}")
    text = ""
    if parts:
        n = (section.get("monte_carlo") or {}).get("n")
        text = (f"Over {fmt(n)} draws of all hydrodynamic coefficients within ±{fmt(level, '%')}, the share of "
                "successful missions is " + "; ".join(parts) + ".")
    offset = anfsmc_offset_facts(results)
    if offset and offset["monte_carlo"] and offset["monte_carlo"][0].get("median") is not None:
        first = offset["monte_carlo"][0]
        predicted = offset["predicted_default"]
        same = (first.get("p95") is not None
                and abs(first["p95"] - first["median"]) <= SAME_IN_EVERY_DRAW * abs(first["median"]))
        near = abs(first["median"] - predicted) <= PREDICTION_TOLERANCE * abs(predicted)
        text += (f" ANFSMC's cross-track RMS on the circle at ±{fmt(first['p'], '%')} has median "
                 f"{fmt(first['median'], 'm', 4)} and 95th percentile {fmt(first.get('p95'), 'm', 4)}; its outer "
                 f"loop alone would settle at χ tan(U/(R K_ψ)) = {fmt(predicted, 'm', 4)}"
                 + (", the same in every draw, whatever the coefficients (not a bug)." if same and near else
                    ", which " + ("the median matches" if near else "the median does not match")
                    + ("" if same else ", and the draws spread") + "."))
    facts = sweep_facts(section.get("sweep") or {})
    complete = [(plane, f) for plane, f in facts.items() if f["iae_at_p"] and f["iae_at_10"]
                and None not in f["iae_at_p"] + f["iae_at_10"]]
    if complete:
        plane, f = complete[0]
        trend = "falls" if f["iae_at_p"][1] < f["iae_at_p"][0] else "rises"
        text += (f" The sweep's worst-vertex IAE of the gain re-designed at each p {trend} from p = {fmt(f['p'][0])} "
                 f"to {fmt(f['p'][1], '%')} ({plane}: {fmt(f['iae_at_p'][0], digits=4)} → "
                 f"{fmt(f['iae_at_p'][1], digits=4)}); with the gain designed for the paper's polytope held fixed it "
                 f"goes {fmt(f['iae_at_10'][0], digits=4)} → {fmt(f['iae_at_10'][1], digits=4)}.")
    topic = f"robustness beyond ±{fmt(level, '%')}" if level is not None else "robustness"
    return [{"topic": topic, "text": text.strip()}] if text else []


def _smallest_level(cases: Sequence[Mapping]):
    """The smallest uncertainty level ±p % of the Monte Carlo cases (the paper's polytope), None if none."""
    levels = [c.get("p_percent") for c in cases if isinstance(c.get("p_percent"), (int, float))]
    return min(levels) if levels else None


def _model_error(results: Mapping) -> list[dict]:
    """What the corrected laws' exact zeros depend on: model error (study.paper.model_error) and the Monte Carlo."""
    section = results.get("model_error") or {}
    worst: dict[str, dict] = {}
    for case in section.get("cases") or []:
        kind = str(case.get("case", "")).rsplit(" × ", 1)[0]
        entry = worst.setdefault(kind, {"failed": False, "corrected": {}, "paper": {}})
        for controller, key in (("proposed_corrected", "corrected"), ("proposed", "paper")):
            run = (case.get("controllers") or {}).get(controller) or {}
            if run.get("failed"):
                entry["failed"] = True
                continue
            for metric in ("final_depth_error_m", "cross_track_rms_after_transient_m"):
                if run.get(metric) is not None:
                    entry[key][metric] = max(entry[key].get(metric, 0.0), run[metric])

    def metres(value) -> str:
        return fmt(value, "m", round_off=True)

    parts = [f"{kind} off: " + ("a run fails; " if entry["failed"] else "")
             + f"final depth error up to {metres(entry['corrected'].get('final_depth_error_m'))} "
             f"(paper's laws {metres(entry['paper'].get('final_depth_error_m'))}), cross-track RMS up to "
             f"{metres(entry['corrected'].get('cross_track_rms_after_transient_m'))} "
             f"(paper's laws {metres(entry['paper'].get('cross_track_rms_after_transient_m'))})"
             for kind, entry in worst.items()]
    text = ""
    if parts:
        text = ("The corrected laws' zero offsets on the circle hold only where the plant equals their nominal model: "
                "their trim feed-forward uses W − B, z_B·B and the steady-turn coefficients, which the paper's "
                "polytope (added masses only) does not vary. On the Fig. 9 circle with the plant off that model, "
                "worst of both signs and both conditions: " + "; ".join(parts) + ".")
    monte_carlo = (results.get("robustness") or {}).get("monte_carlo") or {}
    shares = []
    for case in monte_carlo.get("cases") or []:
        stats = case.get("controllers") or {}
        if "proposed_corrected" in stats and "proposed" in stats:
            shares.append(f"{label(case.get('mission', ''))} at ±{fmt(case.get('p_percent'), '%')}: "
                          f"{fmt(100 * stats['proposed_corrected']['success_fraction'], '%')} corrected vs "
                          f"{fmt(100 * stats['proposed']['success_fraction'], '%')} with the paper's laws")
    if shares:
        text += (" Over the Monte Carlo draws of every coefficient the share of successful missions is "
                 + "; ".join(shares) + ".")
    disturbances = ((results.get("robustness") or {}).get("disturbances") or {}).get("cases") or {}
    aborted = [name for name, case in disturbances.items()
               if not (((case.get("controllers") or {}).get("proposed_corrected") or {}).get("completed", True))]
    if disturbances:
        text += (" In the disturbance cases the corrected laws abort in "
                 + (", ".join(aborted) if aborted else "none") + ".")
    return [{"topic": "what the corrected laws' exact zeros depend on", "text": text.strip()}] if text else []


def _fig8_divergence(results: Mapping) -> list[dict]:
    """The Fig. 8 run of our gain: diverges or completes, and why (:mod:`study.paper.fig8_diagnosis`)."""
    entry = results.get("fig8_diagnosis")
    if not entry:
        return []
    text = diagnosis_sentence(entry)
    return [{"topic": "the Fig. 8 divergence", "text": text}] if text else []


def findings(results: Mapping) -> list[dict]:
    """Paragraphs ``{"topic", "text"}`` of the findings summary (see the module docstring)."""
    claims = results.get("claims") or []
    conditions = condition_names(results)
    subjects = (results.get("sensitivity") or {}).get("subjects") or ["proposed"]
    subject = subjects[0]
    paragraphs: list[dict] = []
    if claims:
        paragraphs += _verdicts(results, claims, conditions, subject)
        paragraphs += _deciders(claims, subject)
        paragraphs += _actuators(results, claims, conditions)
    paragraphs += _tuning(results, conditions)
    paragraphs += _fig8_divergence(results)
    paragraphs += _corrected(results, claims, conditions)
    paragraphs += _model_error(results)
    paragraphs += _audit(results)
    paragraphs += _printed_gain(results, conditions)
    paragraphs += _robustness(results)
    return paragraphs
