"""The findings summary at the top of the report, generated from ``results.json``.

:func:`findings` returns a list of ``{"topic", "text"}`` paragraphs (plain
text with Unicode; the renderer escapes it).  Every number in them is read
from the results of the run (or, for the failure cost of the tuning
objective, from :data:`study.tune_anfsmc.FAILURE_COST`); nothing is typed
in, so a change of the study changes the summary with it.  Topics, in order:

1. ``verdicts`` -- how many claims are reproduced on the whole sensitivity
   grid, on none of it, or depending on a choice, and which ones;
2. ``what decides the verdicts`` -- the choices of the grid that flip
   verdicts (actuator, saturation, outer gains, tuning seed, the condition);
3. ``actuators`` -- what the two study conditions (ideal fins vs a servo)
   change, for the verdicts and for the printed gain's runs;
4. ``tuning`` -- the equal budget and what it bought each controller;
5. ``the dropped ψ̇_D term and the trim`` -- the paper's laws against the
   corrected laws on the Fig. 9 circle, and the claims the correction turns;
6. ``audit of the printed gains`` -- P, K and the stability margins of the
   printed design;
7. ``printed gain on the circle`` -- the printed K over the yaw-gain window.

A paragraph whose inputs are absent from ``results`` is left out.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Mapping, Sequence

__all__ = ["findings", "fmt", "claim_name"]

_CONTROLLER = {"proposed": "our robust gain", "proposed_corrected": "the corrected laws",
               "paper_gain": "the printed gain", "anfsmc": "ANFSMC"}


def fmt(value, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (``"—"`` for None, ``"∞"`` for inf)."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    value = float(value)
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    if value == 0:
        return "0"
    if 1e-3 <= abs(value) < 1e5:
        return f"{value:.{digits}g}"
    return f"{value:.{digits - 1}e}"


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
    if value == "failed":
        return "the run fails"
    return f"{fmt(value)} {unit}".strip()


def _conditions(results: Mapping) -> list[str]:
    names = list(results.get("conditions") or {}) or list(results.get("scenarios") or {})
    return sorted(names, key=lambda n: (n != "paper", names.index(n)))


def _base_verdict(claim: Mapping, condition: str, subject: str):
    return ((((claim.get("conditions") or {}).get(condition) or {}).get("verdicts")) or {}).get(subject)


def _grid_count(entry: Mapping) -> str:
    points = entry.get("points")
    return f"{int(round(entry.get('fraction_reproduced', 0.0) * points))} of {points}" if points else "—"


# ----------------------------------------------------------------------
def _verdicts(results: Mapping, claims: Sequence[Mapping], conditions: Sequence[str], subject: str) -> list[dict]:
    robust_yes = [c for c in claims if c.get("headline") == "reproduced (robust)"]
    robust_no = [c for c in claims if c.get("headline") == "not reproduced (robust)"]
    depends = [c for c in claims if c not in robust_yes and c not in robust_no]
    points = (results.get("sensitivity") or {}).get("grid") or []
    per_condition = []
    for condition in conditions:
        counts = Counter(_base_verdict(c, condition, subject) for c in claims)
        per_condition.append(f"at the {condition} condition's base point {counts.get('reproduced', 0)} reproduced, "
                             f"{counts.get('partly reproduced', 0)} partly, {counts.get('not reproduced', 0)} not "
                             f"reproduced, {counts.get('not evaluated', 0)} not evaluated")
    text = (f"Of the paper's {len(claims)} claims tested, for {_CONTROLLER.get(subject, subject)}, "
            f"{len(robust_yes)} are reproduced at every one of the {len(points)} points of the sensitivity grid "
            f"({_names(robust_yes)}); {len(robust_no)} at none ({_names(robust_no)}); {len(depends)} depend on a "
            f"choice the paper leaves open (grid points where each is reproduced: "
            + "; ".join(f"{claim_name(c)} {_grid_count((c.get('sensitivity') or {}).get(subject) or {})}"
                        for c in depends)
            + "). " + "; ".join(per_condition).capitalize() + ".")
    return [{"topic": "verdicts", "text": text}]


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
        from study.report_labels import label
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
    try:
        from study.tune_anfsmc import FAILURE_COST
    except ImportError:   # pragma: no cover - the study package is always there
        FAILURE_COST = math.inf
    for condition in conditions:
        by_controller = tuning.get(condition) or {}
        entries = {c: e for c, e in by_controller.items() if isinstance(e, Mapping) and "objective" in e}
        if not entries:
            continue
        evaluations = sorted({e.get("evaluations") for e in entries.values()}, key=lambda v: (v is None, v))
        equal = (f"{fmt(evaluations[0])} evaluations each" if len(evaluations) == 1
                 else "unequal evaluations (" + ", ".join(f"{c} {fmt(e.get('evaluations'))}"
                                                          for c, e in entries.items()) + ")")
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
            f"{fmt(budget.get('evaluations_per_plane'))} closed-loop evaluations per plane, the same objective and "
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
    headlines = Counter(((c.get("sensitivity") or {}).get("proposed_corrected") or {}).get("headline") for c in claims)
    headlines.pop(None, None)
    if headlines:
        text += (" Over the sensitivity grid the corrected laws' headlines are: "
                 + ", ".join(f"{n} {h}" for h, n in headlines.most_common()) + ".")
    return [{"topic": "the dropped ψ̇_D term and the trim", "text": text}]


def _audit(results: Mapping) -> list[dict]:
    synthesis = results.get("synthesis") or {}
    horizontal = (synthesis.get("horizontal") or {}).get("paper") or {}
    vertical = (synthesis.get("vertical") or {}).get("paper") or {}
    if not (horizontal and vertical):
        return []
    eig = horizontal.get("P_eigenvalues") or []
    nominal = (horizontal.get("closed_loop_max_real") or {}).get("nominal")
    cascade = horizontal.get("cascade_stable_K_psi_range") or [None, None]
    text = (f"The printed horizontal P is {'' if eig and min(eig) > 0 else 'not '}positive definite (eigenvalues "
            f"{', '.join(fmt(e) for e in eig)}), and the printed horizontal K leaves the (v, r) loop "
            f"{'unstable' if nominal is not None and nominal > 0 else 'stable'} (largest real part {fmt(nominal)} "
            f"1/s at the nominal model)")
    if cascade[0] is not None:
        text += f"; only the yaw cascade stabilises it, for K_ψ > {fmt(cascade[0])} 1/s"
    text += (f". The printed vertical P is {'a' if vertical.get('common_lyapunov') else 'not a'} common Lyapunov "
             f"matrix of the printed vertical K at every vertex (largest real part "
             f"{fmt((vertical.get('closed_loop_max_real') or {}).get('nominal'))} 1/s at the nominal model).")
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
        section = synthesis.get(plane) or {}
        if "max_uncertainty_percent" in section:
            printed = section.get("paper_gain_max_uncertainty_percent")
            capped = " (at least: the search stops there)" if section.get("uncertainty_search_capped") else ""
            margins.append(f"{plane}: our LMI design is feasible up to ±{fmt(section['max_uncertainty_percent'], 4)} %"
                           f"{capped}, the printed K's vertex closed loops are "
                           + (f"Hurwitz up to ±{fmt(printed, 4)} %" if printed is not None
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
            parts.append(f"{condition}: {_run_text(value, 'm final cross-track')}")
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
        tried = ", ".join(fmt(r["heading_gain_per_s"]) for r in rows)
        if ok:
            best = min(ok, key=lambda r: r["final_cross_track_error_m"])
            text += (f" Over the yaw-gain window under the {condition} condition (K_ψ = {tried} 1/s) it follows the "
                     f"circle only for K_ψ = {', '.join(fmt(r['heading_gain_per_s']) for r in ok)} 1/s (best final "
                     f"cross-track {fmt(best['final_cross_track_error_m'])} m at K_ψ = "
                     f"{fmt(best['heading_gain_per_s'])} 1/s, largest rudder {fmt(best.get('max_abs_rudder_rad'))} "
                     "rad).")
        else:
            text += f" Under the {condition} condition it diverges on the circle for every K_ψ tried ({tried} 1/s)."
    fins = {c: ((results.get("conditions") or {}).get(c) or {}).get("fins") or {} for c in conditions}
    saturations = {f.get("max_angle_rad") for f in fins.values()}
    if len(saturations) == 1 and None not in saturations and len(conditions) > 1:
        text += (f" The fin saturation is ±{fmt(next(iter(saturations)))} rad in every condition, so where the "
                 "conditions differ the servo, not the rudder's travel, decides.")
    return [{"topic": "printed gain on the circle", "text": text.strip()}]


def _robustness(results: Mapping) -> list[dict]:
    """The Monte Carlo at the paper's ±10 % and the two results that looked like bugs, in one paragraph."""
    section = results.get("robustness") or {}
    cases = [c for c in (section.get("monte_carlo") or {}).get("cases") or [] if isinstance(c, Mapping)]
    if not cases:
        return []
    parts = []
    for case in cases:
        if case.get("p_percent") != 10.0:
            continue
        stats = case.get("controllers") or {}
        shares = ", ".join(f"{_CONTROLLER.get(c, 'the nominal LQR' if c == 'lqr' else c)} "
                           f"{fmt(100 * s['success_fraction'])} %"
                           for c, s in stats.items() if s.get("success_fraction") is not None)
        from study.report_labels import label
        parts.append(f"{label(case.get('mission', ''))}: {shares}")
    text = ""
    if parts:
        n = (section.get("monte_carlo") or {}).get("n")
        text = (f"Over {n if isinstance(n, int) else fmt(n)} draws of all hydrodynamic coefficients within ±10 %, the share of successful "
                "missions is " + "; ".join(parts) + ".")
    from study.report_robustness import anfsmc_offset_facts, sweep_facts

    offset = anfsmc_offset_facts(results)
    if offset and offset["monte_carlo"]:
        first = offset["monte_carlo"][0]
        text += (f" ANFSMC's cross-track RMS on the circle is {fmt(first['median'], 4)} m in every draw at "
                 f"±{fmt(first['p'])} %: not a bug, "
                 f"its outer loop settles at χ tan(U/(R K_ψ)) = {fmt(offset['predicted_default'], 4)} m whatever "
                 "the coefficients.")
    facts = sweep_facts(section.get("sweep") or {})
    falls = [(plane, f) for plane, f in facts.items() if f["iae_at_p"] and f["iae_at_10"]
             and None not in f["iae_at_p"] + f["iae_at_10"]]
    if falls:
        plane, f = falls[0]
        text += (f" The sweep's worst-vertex IAE falls with p ({plane}: {fmt(f['iae_at_p'][0], 4)} → "
                 f"{fmt(f['iae_at_p'][1], 4)}) because the gain is re-designed, and grows, at every p; with the 10 % "
                 f"gain held fixed it stays at {fmt(f['iae_at_10'][0], 4)} → {fmt(f['iae_at_10'][1], 4)}.")
    return [{"topic": "robustness beyond ±10 %", "text": text.strip()}] if text else []


def findings(results: Mapping) -> list[dict]:
    """Paragraphs ``{"topic", "text"}`` of the findings summary (see the module docstring)."""
    claims = results.get("claims") or []
    conditions = _conditions(results)
    subjects = (results.get("sensitivity") or {}).get("subjects") or ["proposed"]
    subject = subjects[0]
    paragraphs: list[dict] = []
    if claims:
        paragraphs += _verdicts(results, claims, conditions, subject)
        paragraphs += _deciders(claims, subject)
        paragraphs += _actuators(results, claims, conditions)
    paragraphs += _tuning(results, conditions)
    paragraphs += _corrected(results, claims, conditions)
    paragraphs += _audit(results)
    paragraphs += _printed_gain(results, conditions)
    paragraphs += _robustness(results)
    return paragraphs
