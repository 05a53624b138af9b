"""The paper's printed design next to ours: Fig. 3 (the live Drake diagram), Tables 2-4, the
linearization, the gains P, Q, R, K and the audit of the printed gains."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aurv_drake.model import paper
from study.report.base import (COEFFICIENT_TEXT, PLANE_PRINTED, PLANE_TABLE, PLANE_TEXT, PRINTED_SCALE, Comparison,
                               ReportData, compare_arrays, discussion_html, figure_html, missing_html, number_list,
                               printed_tolerance, scale_text, table_html)
from study.report.format import esc, fixed, num, signed


def fig3_html(report: ReportData, diagram=None) -> str:
    """Fig. 3 drawn from the live Drake Diagram of the Fig. 9 mission (our gains)."""
    import tempfile

    from study.report.diagram_figure import diagram_graph, draw_diagram

    if diagram is None:
        from aurv_drake.loops.diagrams import MakeCircle3DDiagram, gain_controllers
        gains = {}
        for plane in ("vertical", "horizontal"):
            K = report.get("synthesis", plane, "drake", "K")
            if K is None:
                return missing_html(report, f"synthesis.{plane}.drake.K (needed to build the Fig. 3 diagram)")
            gains[plane] = np.asarray(K, dtype=float)
        diagram, _ = MakeCircle3DDiagram(gain_controllers(gains))

    with tempfile.TemporaryDirectory() as tmp:
        # Descriptions go under the drawing as text: inside the blocks they would widen the drawing
        # and shrink its text below 9 px at the page's width.
        svg = draw_diagram(diagram, Path(tmp) / "fig3.svg", show_types=False, rows=2).read_bytes()
    described = diagram_graph(diagram, lambda system: str(getattr(system, "description", "") or ""))
    blocks = [(n.name, n.description) for n in described.systems if n.description]
    graph = diagram_graph(diagram)
    caption = (f'<a class="figlink" href="#fig3"><b>Fig. 3.</b></a> Controller Configuration in 3D Plane (paper). '
               f"Ours: the Drake <code>Diagram</code> <code>{esc(diagram.get_name())}</code> of the Fig. 9 mission, "
               f"drawn from the live system ({len(graph.systems)} blocks, {len(graph.edges)} wires), laid out with "
               "grandalf in two rows (the second row continues the first) and drawn with matplotlib (no Graphviz).")
    parts = ["The same cascade as the paper's Fig. 3: the Serret-Frenet guidance and the backstepping laws "
             "(kinematics) turn the path into yaw-rate and pitch references, which the state-feedback laws "
             "(dynamics) of the two planes track through the fin servos."]
    gains = [f"{esc(plane)} K = {number_list(report.get('synthesis', plane, 'drake', 'K'))}"
             for plane in ("vertical", "horizontal") if report.get("synthesis", plane, "drake", "K") is not None]
    if gains:
        parts.append("The controller blocks carry our gains (" + "; ".join(gains) + ", results.json synthesis).")
    settings = report.get("scenario_settings", "fig9_circle_3d", default={}) or {}
    if settings.get("look_ahead_m") is not None and settings.get("heading_gain_per_s") is not None:
        parts.append(f"The guidance uses the look-ahead χ = {num(settings['look_ahead_m'])} m and the yaw "
                     f"backstepping K<sub>ψ</sub> = {num(settings['heading_gain_per_s'])} 1/s, the scenario's "
                     "settings; the wire from the vehicle's state back to the plane selector closes the loop.")
    caption += discussion_html(" ".join(parts))
    if blocks:
        caption += ('<details class="blocks"><summary>What each block computes</summary><dl>'
                    + "".join(f"<dt><code>{esc(name)}</code></dt><dd>{esc(text)}</dd>" for name, text in blocks)
                    + "</dl></details>")
    return ('<section id="fig3-section">' + figure_html("fig3", svg, "image/svg+xml", caption, "diagram")
            + "</section>")


def tables23_html(report: ReportData) -> str:
    """Tables 2 and 3: coefficient ranges of the polytope, paper vs ours."""
    parts = []
    for plane in ("vertical", "horizontal"):
        element_id, number, printed = PLANE_TABLE[plane]
        vertices = report.get("linearization", plane, "vertices")
        if not vertices:
            parts.append(missing_html(report, f"linearization.{plane}.vertices"))
            continue
        rows = []
        for name, (lo, hi) in printed.items():
            values = [float(v["parameters"][name]) for v in vertices if name in v.get("parameters", {})]
            if not values:
                parts.append(missing_html(report, f"linearization.{plane}.vertices[*].parameters.{name}"))
                continue
            ours = compare_arrays([lo, hi], [min(values), max(values)],
                                  [printed_tolerance(lo), printed_tolerance(hi)])
            flags = ["beyond" if b else "" for b in ours.beyond]
            rows.append([COEFFICIENT_TEXT.get(name, esc(name)), f"±{num(paper.UNCERTAINTY_PERCENT)} %",
                         f"{num(lo, 6)} ≤ · ≤ {num(hi, 6)}",
                         f"{num(min(values), 6)} ≤ · ≤ {num(max(values), 6)}",
                         f'<span class="{flags[0]}">{signed(ours.difference[0], 2)}</span>, '
                         f'<span class="{flags[1]}">{signed(ours.difference[1], 2)}</span>'])
        caption = (f"<b>Table {number}.</b> Ranges of the uncertain added-mass coefficients in the "
                   f"{PLANE_TEXT[plane]} [kg, kg m²]: paper, ours (from the polytope vertices of "
                   "results.json) and the difference (flagged where beyond the printed precision).")
        parts.append(table_html(["coefficient", "uncertainty", "paper", "ours", "Δ (lower, upper)"], rows,
                                element_id, caption))
    return "".join(parts)


def _matrix_html(title: str, comparison: Comparison, scale: float, column: bool = False) -> str:
    """A matrix as a grid of cells 'ours / paper / Δ', in the paper's printed scale (a vector as a
    column with ``column``, as the paper prints G_T)."""
    shape = (lambda a: np.reshape(a, (-1, 1))) if column else np.atleast_2d
    printed = shape(comparison.printed) / scale
    ours = shape(comparison.ours) / scale
    diff = ours - printed
    beyond = shape(comparison.beyond)
    rows = []
    for i in range(printed.shape[0]):
        cells = []
        for j in range(printed.shape[1]):
            cls = "cell beyond" if beyond[i, j] else "cell"
            cells.append(f'<td class="{cls}"><span class="ours">{fixed(ours[i, j])}</span>'
                         f'<span class="paper">{fixed(printed[i, j])}</span>'
                         f'<span class="diff">Δ {signed(diff[i, j])}</span></td>')
        rows.append("<tr>" + "".join(cells) + "</tr>")
    flagged = int(np.count_nonzero(beyond))
    summary = (f"max |Δ| = {num(comparison.max_abs_difference / scale)}"
               f"{' (printed units)' if scale != 1.0 else ''}; "
               + (f'<span class="beyond">{flagged} of {beyond.size} entries beyond the printed precision</span>'
                  if flagged else ("within the printed precision" if beyond.size == 1 else
                                   "all entries within the printed precision")))
    return (f'<div class="matrix"><div class="matrix-title">{title}{scale_text(scale)}</div>'
            f'<table class="grid">{"".join(rows)}</table><div class="matrix-note">{summary}</div></div>')


def _printed_comparison(printed, ours, scale: float) -> Comparison:
    return compare_arrays(printed, ours, 0.5 * 10.0 ** (-paper.PRINTED_DECIMALS) * scale)


def linearization_html(report: ReportData) -> str:
    """Nominal (H, G, C) and vertex (H_i, G_i) of both planes: paper vs ours."""
    parts = ['<p class="legend">Each cell: <span class="ours">ours</span> / <span class="paper">paper</span> / '
             f"Δ = ours − paper; cells beyond the printed precision (0.5×10<sup>−{paper.PRINTED_DECIMALS}</sup> "
             "in the printed scale) are flagged.</p>"]
    for plane in ("vertical", "horizontal"):
        section = report.get("linearization", plane)
        printed = PLANE_PRINTED[plane]
        if section is None:
            parts.append(missing_html(report, f"linearization.{plane}"))
            continue
        point = ", ".join(num(v) for v in section.get("equilibrium", []))
        parts.append(f"<details open id=\"linearization-{plane}\"><summary>{esc(PLANE_TEXT[plane]).capitalize()} "
                     f"(operating point [{point}], u = {num(paper.SURGE_SPEED)} m/s)</summary><div class='matrices'>")
        for name in ("H", "G", "C"):
            if name in section:
                scale = PRINTED_SCALE[plane][name]
                parts.append(_matrix_html(f"{name}<sub>T</sub> (nominal)",
                                          _printed_comparison(printed[name], section[name], scale), scale,
                                          column=name == "G"))
        for index, (ours, theirs) in enumerate(zip(section.get("vertices", []), printed["vertices"]), start=1):
            for name in ("H", "G"):
                parts.append(_matrix_html(f"{name}<sub>T{index}</sub>",
                                          _printed_comparison(theirs[name], ours[name], 1.0), 1.0,
                                          column=name == "G"))
        parts.append("</div></details>")
    return "".join(parts)


def _weights(report: ReportData, plane: str):
    """Our Q and R if results.json records them (synthesis.<plane>.drake or .weights)."""
    for path in (("synthesis", plane, "drake"), ("synthesis", plane, "weights")):
        node = report.get(*path, default={}) or {}
        if "Q" in node and "R" in node:
            return node["Q"], node["R"]
    return None


def _plain_matrix_html(title: str, values, scale: float | None = None, note: str = "") -> str:
    """A matrix in its own engineering notation (``scale`` None: ours) or as the paper prints it
    (divided by the factor printed in front of it, four decimals)."""
    matrix = np.atleast_2d(np.asarray(values, dtype=float))
    rows = []
    for row in matrix:
        cells = "".join(f'<td class="cell"><span class="{"ours" if scale is None else "paper"}">'
                        f"{num(v) if scale is None else fixed(v / scale)}</span></td>" for v in row)
        rows.append(f"<tr>{cells}</tr>")
    return (f'<div class="matrix"><div class="matrix-title">{title}{scale_text(scale or 1.0)}</div>'
            f'<table class="grid">{"".join(rows)}</table>'
            + (f'<div class="matrix-note">{note}</div>' if note else "") + "</div>")


def _horizontal_sign_note(report: ReportData) -> str:
    """The sign of our horizontal K against the printed one, with the audit's evidence."""
    ours = report.get("synthesis", "horizontal", "drake", "K")
    if ours is None:
        return ""
    ours = np.ravel(np.asarray(ours, dtype=float))
    printed = np.ravel(paper.HORIZONTAL["K"])
    if ours.shape != printed.shape:
        return ""
    names = ("v", "r")
    differ = [names[i] for i in range(len(ours)) if np.sign(ours[i]) != np.sign(printed[i])]
    sign = lambda k: "(" + ", ".join("+" if v > 0 else "−" for v in k) + ")"  # noqa: E731
    if not differ:
        return (f"<p class=\"legend\"><b>Sign of the horizontal K.</b> Ours, {number_list(ours)}, has the printed sign "
                f"pattern {sign(printed)}.</p>")
    text = (f"<p class=\"legend\"><b>Sign of the horizontal K.</b> Ours is {number_list(ours)}, sign pattern "
            f"{sign(ours)}; the printed K is {number_list(printed)}, {sign(printed)}: the {', '.join(differ)} "
            + ("entry differs" if len(differ) == 1 else "entries differ") + " in sign.")
    closed = report.get("synthesis", "horizontal", "paper", "closed_loop_max_real")
    G = report.get("linearization", "horizontal", "G")
    if closed and G is not None:
        scale = PRINTED_SCALE["horizontal"]["G"]
        same = not _printed_comparison(paper.HORIZONTAL["G"], G, scale).beyond.any()
        worst = max([closed["nominal"]] + list(closed["vertices"]))
        text += (" The printed K on our linearization (whose G<sub>T</sub> "
                 + ("matches the printed column to the printed precision" if same else
                    "differs from the printed column, see above")
                 + f") gives a largest closed-loop real part of {num(closed['nominal'])} 1/s at the nominal "
                 f"model and {num(worst)} 1/s over the vertices"
                 + (": with the printed sign the steering loop is unstable, ours is stable." if worst > 0 else "."))
    return text + "</p>"


def synthesis_html(report: ReportData) -> str:
    """P, Q, R, K of both planes: ours in our own notation next to the paper's as printed, with no Δ
    (the two designs solve different programs, see the assumptions); the cvxpy cross-check of K."""
    parts = ['<p class="legend">Our P, Q, R come from the corrected, well-posed synthesis (guaranteed-cost '
             "robust LQR, see the assumptions): a different program from the paper's, so P, Q, R and K are "
             "not expected to agree and no difference is flagged. Ours are in their own engineering notation, "
             "the paper's as printed (with its factor in front).</p>"]
    for plane in ("vertical", "horizontal"):
        design = report.get("synthesis", plane, "drake")
        if design is None:
            parts.append(missing_html(report, f"synthesis.{plane}.drake"))
            continue
        printed = PLANE_PRINTED[plane]
        scales = PRINTED_SCALE[plane]
        parts.append(f"<details open id=\"synthesis-{plane}\"><summary>{esc(PLANE_TEXT[plane]).capitalize()}"
                     "</summary>")
        weights = _weights(report, plane)
        for name, ours in (("P", design.get("P")), ("Q", weights[0] if weights else None),
                           ("R", weights[1] if weights else None),
                           ("K", design.get("K"))):
            title = "K<sub>TR</sub>" if name == "K" else name
            parts.append("<div class='matrices'>")
            if ours is not None:
                solver = f" (Drake, {esc(design.get('solver', ''))})" if name == "K" else ""
                parts.append(_plain_matrix_html(f"{title}, ours{solver}", ours))
            else:
                parts.append(missing_html(report, f"synthesis.{plane}.drake.{name} (our design)"))
            parts.append(_plain_matrix_html(f"{title}, paper", printed[name], scales[name]))
            parts.append("</div>")
        cvx = report.get("synthesis", plane, "cvxpy")
        if cvx is not None:
            cross = compare_arrays(design["K"], cvx["K"], 0.0)
            parts.append(f'<div class="matrix-note">cvxpy cross-check ({esc(cvx.get("solver", ""))}): '
                         f"max |K<sub>Drake</sub> − K<sub>cvxpy</sub>| = {num(cross.max_abs_difference)}"
                         f"; solve times {num(design.get('seconds'))} s (Drake), "
                         f"{num(cvx.get('seconds'))} s (cvxpy).</div>")
        if plane == "horizontal":
            parts.append(_horizontal_sign_note(report))
        parts.append("</details>")
    return "".join(parts)


def audit_html(report: ReportData) -> str:
    """Audit of the paper's printed gains and our certificates (results.json "synthesis")."""
    rows = []
    for plane in ("vertical", "horizontal"):
        section = report.get("synthesis", plane)
        if section is None:
            return missing_html(report, f"synthesis.{plane}")
        audit = section.get("paper", {})
        name = esc(PLANE_TEXT[plane])
        printed = PLANE_PRINTED[plane]
        if "K_recomputed" in audit:
            recomputed = compare_arrays(printed["K"], audit["K_recomputed"], 0.5e-4)
            rows.append([name, "K recomputed from the printed P, R as R⁻¹ G<sub>T</sub><sup>T</sup> P (eq. 53)",
                         number_list(printed["K"]), number_list(audit["K_recomputed"]),
                         f"max |Δ| = {num(recomputed.max_abs_difference)}"])
        if "P_eigenvalues" in audit:
            smallest = min(audit["P_eigenvalues"])
            rows.append([name, "eigenvalues of the printed P", "P > 0 claimed", number_list(audit["P_eigenvalues"]),
                         "positive definite" if smallest > 0 else '<span class="beyond">not positive definite</span>'])
        if "common_lyapunov" in audit:
            ok = bool(audit["common_lyapunov"])
            rows.append([name, "printed P is a common Lyapunov matrix for the printed K at every vertex",
                         "claimed (Theorem 4)", "yes" if ok else "no",
                         "confirmed" if ok else '<span class="beyond">refuted</span>'])
        closed = audit.get("closed_loop_max_real")
        if closed:
            worst = max([closed["nominal"]] + list(closed["vertices"]))
            rows.append([name, "largest real part of the closed-loop eigenvalues with the printed K [1/s] "
                               "(nominal; vertices 1-4)", "stable claimed",
                         f"{num(closed['nominal'])}; {number_list(closed['vertices'])}",
                         "Hurwitz" if worst < 0 else '<span class="beyond">unstable</span>'])
        if "cascade_stable_K_psi_range" in audit:
            interval = audit["cascade_stable_K_psi_range"]
            # An unbounded range is stored with hi = null (JSON has no infinity).
            upper = "∞" if interval and (interval[1] is None or audit.get("cascade_K_psi_unbounded_above")) \
                else (num(interval[1]) if interval else "")
            text = "empty" if not interval else f"({num(interval[0])}, {upper})"
            rows.append([name, "yaw gain K<sub>ψ</sub> [1/s] for which the yaw cascade (Theorem 2) with the "
                               "printed K is stable at the nominal model and every vertex",
                         "any K<sub>ψ</sub> > 0 (Theorem 2)", text,
                         "restricts K<sub>ψ</sub>" if interval else '<span class="beyond">no stable gain</span>'])
        if "paper_gain_max_uncertainty_percent" in section:
            rows.append([name, "largest ±p % on the plane's two added-mass coefficients: printed K, every "
                               "vertex closed loop Hurwitz (vertex eigenvalues only: necessary, not a "
                               "certificate for the polytope) / our synthesis, LMI feasible (a common "
                               "Lyapunov function certifies the whole polytope)",
                         f"±{num(paper.UNCERTAINTY_PERCENT)} %",
                         f"{num(section['paper_gain_max_uncertainty_percent'])} % / "
                         f"{num(section.get('max_uncertainty_percent'))} %", ""])
        for stack in ("drake", "cvxpy"):
            design = section.get(stack)
            if design and "certificate" in design:
                c = design["certificate"]
                valid = (c["P_min_eig"] > 0 and max(c["lyapunov_max_eig"]) < 0
                         and max(c["closed_loop_max_real"]) < 0)
                rows.append([name, f"certificate of our {stack} design ({esc(design.get('solver', ''))}): "
                                   "λ<sub>min</sub>(P); λ<sub>max</sub> of the vertex Lyapunov matrices; "
                                   "closed-loop max Re λ [1/s]", "",
                             f"{num(c['P_min_eig'])}; {number_list(c['lyapunov_max_eig'])}; "
                             f"{number_list(c['closed_loop_max_real'])}",
                             "valid" if valid else '<span class="beyond">invalid</span>'])
    return table_html(["plane", "check", "paper", "ours", "verdict"], rows, "audit-table",
                      "Audit of the printed designs of Section 5 and the certificates of ours, recomputed "
                      "from (K, P) after each solve.")


def table4_html(report: ReportData) -> str:
    """Table 4: the spline coefficients, paper vs the scenario the study ran."""
    settings = report.get("scenario_settings", "fig8_spline")
    if not settings or "x_coefficients" not in settings or "y_coefficients" not in settings:
        return missing_html(report, "scenario_settings.fig8_spline.x_coefficients / y_coefficients")
    rows = []
    for symbol, key, printed in (("p", "x_coefficients", paper.TABLE4["p"]),
                                 ("q", "y_coefficients", paper.TABLE4["q"])):
        ours = list(settings[key])
        width = max(len(printed), len(ours))
        printed_full = list(printed) + [0.0] * (width - len(printed))
        ours_full = ours + [0.0] * (width - len(ours))
        comparison = compare_arrays(printed_full, ours_full, [printed_tolerance(v) for v in printed_full])
        for i in range(width):
            flag = ' class="beyond"' if comparison.beyond[i] else ""
            rows.append([f"{symbol}<sub>{i}</sub>", num(printed_full[i]), num(ours_full[i]),
                         f"<span{flag}>{num(comparison.difference[i])}</span>"])
    return table_html(["coefficient", "paper", "ours", "Δ"], rows, "table4",
                      "<b>Table 4.</b> Spline Path Parameter Values: x<sub>D</sub>(c) = Σ p<sub>i</sub> c<sup>i</sup>, "
                      "y<sub>D</sub>(c) = Σ q<sub>i</sub> c<sup>i</sup> [m]; ours from results.json "
                      "scenario_settings.fig8_spline.")
