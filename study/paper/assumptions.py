"""The study's assumptions table: every unstated parameter and corrected equation, our choice and why.

Collected from where each choice is made (the library's model corrections,
identification and scenario defaults, the study conditions, the ANFSMC
reconstruction, the corrected laws and the tuning); ``results.json``
``assumptions``.
"""

from __future__ import annotations

__all__ = ["assumption_records"]


def assumption_records() -> list[dict[str, str]]:
    """Every unstated parameter and corrected equation, with our choice and the reason."""
    from aurv_drake.loops import scenarios
    from aurv_drake.model.parameters import IDENTIFICATION_ASSUMPTIONS
    from aurv_drake.model.plant import MODEL_CORRECTIONS
    from aurv_drake.design.synthesis import PAPER_CORRECTIONS
    from study.paper.conditions import condition_assumptions

    records = [*IDENTIFICATION_ASSUMPTIONS, *MODEL_CORRECTIONS, *PAPER_CORRECTIONS, *scenarios.assumptions(),
               *condition_assumptions()]
    records.extend(_extra_assumptions())
    return [{key: str(record[key]) for key in ("item", "paper", "ours", "reason")} for record in records]


def _on_bounds(frozen, seed) -> str:
    """``"controller plane: names (condition)"`` of every tuned value on a bound of its box."""
    parts = []
    for condition, by_controller in sorted(frozen[str(seed)].items()):
        for controller, planes in sorted(by_controller.items()):
            for plane, record in planes.items():
                if record.get("on_bound"):
                    parts.append(f"{controller} {plane} {', '.join(record['on_bound'])} ({condition})")
    return "; ".join(parts)


def _extra_assumptions() -> list:
    """The ANFSMC reconstruction, the corrected laws and the tuning (issues 5, 10)."""
    from aurv_drake.model.anfsmc import ANFSMC_ASSUMPTIONS
    from study.paper.paper_runs import SCENARIO_CONTROLLERS
    from study.paper.tuning import EVALUATIONS_PER_DIMENSION, SEEDS, load_frozen, parameter_space, tuned_parameters

    # The library's ANFSMC defaults (first-round tuning) are not what the study runs: its gains
    # come from the equal-budget tuning of each condition.
    records = [r for r in ANFSMC_ASSUMPTIONS if r["item"] not in ("ANFSMC pitch gains", "ANFSMC yaw gains")]
    frozen = load_frozen()
    for condition in ("paper", "realistic"):
        tuned = tuned_parameters(condition, "anfsmc", SEEDS[0], frozen)
        for plane, channel in (("vertical", "pitch"), ("horizontal", "yaw")):
            units = {p.name: p.unit for p in parameter_space("anfsmc", plane)}
            values = ", ".join(f"{name} = {value:.4g} {units.get(name, '')}".rstrip()
                               for name, value in tuned[plane].items())
            records.append({"item": f"ANFSMC {channel} gains and outer gains, condition '{condition}'",
                            "paper": "not printed", "ours": values,
                            "reason": "python -m study.paper.tuning (the same optimizer, budget, objective and training "
                                      "manoeuvres as every other controller; start at the centre of the search box)"})
    from study.paper.tuning import TRAINING_INTEGRATOR

    records.append({
        "item": "integrator of the tuning runs", "paper": "not stated (Simulink defaults)",
        "ours": f"{TRAINING_INTEGRATOR.scheme}, target accuracy {TRAINING_INTEGRATOR.target_accuracy:g}, "
                f"samples every {TRAINING_INTEGRATOR.sample_period_s:g} s (the figures' accuracy)",
        "reason": "the objective J has a fin-rate term; at the accuracy 1e-3 of earlier revisions ANFSMC's fin "
                  "rate is an integration artefact (tests/test_convergence.py), so every controller was tuned "
                  "again at the converged accuracy"})
    from aurv_drake.model.corrected import DEFAULT_MAX_YAW_RATE

    r_max = {condition: tuned_parameters(condition, "proposed_corrected", SEEDS[0], frozen)["horizontal"]
             ["max_yaw_rate_rad_s"] for condition in ("paper", "realistic")}
    records.extend([
        {"item": "proposed_corrected: yaw law (29)", "paper": "r_D = -K_ψ ψ_E (the proof of Theorem 2 drops ψ̇_D, eq. 32)",
         "ours": "r_D = ψ̇_D − K_ψ ψ_E, ψ̇_D = ψ̇_t − d/dt atan(y_f/t / √(χ² + x_f/t²)) from eqs. (20), (35)",
         "reason": "the backstepping step with ψ̇_E = r - ψ̇_D; the sideslip-rate term d/dt atan(v/u) is left out "
                   "(it needs v̇, which is feedthrough from the rudder: an algebraic loop)"},
        {"item": "proposed_corrected: trim feed-forward", "paper": "δ = -K x (eqs. 37, 50)",
         "ours": "δ = δ*(ref) - K (x - x*(ref)), (x*, δ*) the nominal equilibrium consistent with θ_D or r_D",
         "reason": "removes the steady depth offset of the W - B and z_B B terms and the steady-turn rudder/sway "
                   "offset; the added masses of the polytope do not enter an equilibrium, so K and its robust "
                   "certificate are unchanged"},
        {"item": "proposed_corrected: yaw-rate reference limit r_max", "paper": "not stated (no trim)",
         "ours": "the inner loop's whole yaw-rate reference is clipped, r_lim = clip(r_D, ±r_max), in the target "
                 "state [v*(r_lim), r_lim] and in the trim δr*(r_lim); r_max tuned per condition: "
                 + "; ".join(f"{condition} {r_max[condition]:.3g} rad/s" for condition in ("paper", "realistic"))
                 + f" (library default {DEFAULT_MAX_YAW_RATE:.3g} rad/s: the rate whose steady rudder is half the "
                   "±0.4 rad travel)",
         "reason": "with the trim the inner loop tracks r_D exactly, and a steady rudder beyond the travel leaves "
                   "the open-loop unstable sway-yaw plant uncontrolled; r_max is tuned on the training manoeuvres "
                   "with the other parameters (study.paper.tuning), in the box of the yaw rates whose steady rudder is "
                   "10 % to 100 % of the travel: no value read off Figs. 5-9"},
    ])
    for condition in ("paper", "realistic"):
        parts = []
        for controller in SCENARIO_CONTROLLERS:
            tuned = tuned_parameters(condition, controller, SEEDS[0], frozen)
            parts.append(f"{controller}: K_p = {tuned['vertical']['depth_gain_per_m']:.3g} 1/m, "
                         f"θ_G = {tuned['vertical']['approach_angle_rad']:.3g} rad, "
                         f"K_ψ = {tuned['horizontal']['heading_gain_per_s']:.3g} 1/s")
        records.append({"item": f"outer gains K_p, θ_G (eq. 25), K_ψ (eq. 29) as run, condition '{condition}'",
                        "paper": "not stated", "ours": "; ".join(parts),
                        "reason": "tuned per controller by python -m study.paper.tuning; the scenario defaults listed above "
                                  "(K_p, θ_G, K_ψ) are the library's defaults and the first round's hand choice, "
                                  "used by the robustness study only"})
    records.append({"item": "tuning of every controller (Q/R weights, outer gains K_p, θ_G, K_ψ, ANFSMC gains)",
                    "paper": "not stated (the printed P, Q, R, K only)",
                    "ours": f"the same optimizer, {EVALUATIONS_PER_DIMENSION} × (n + 1) closed-loop evaluations "
                            "for a plane with n tuned parameters (the same effort per parameter), every search "
                            "started at the centre of its box, the same objective and training scenarios (none of "
                            "Figs. 5-9), per condition; frozen in study/paper/tuning_results.json "
                            "(python -m study.paper.tuning --search)",
                    "reason": "verdicts must not depend on which controller got more tuning effort; the printed "
                              "gain keeps its K and tunes only its outer gains"})
    records.extend([
        {"item": "values checked against Figs. 5-9 (audit)", "paper": "—",
         "ours": "the Fig. 7 schedule and band are back at the first choice (0.5, 1.0, 0.75 rad; 0.02 rad), "
                 "made before any run; r_max is tuned (above); the Fig. 6 settling claim reads the periodic "
                 "settling time beside the absolute-band one",
         "reason": "a value chosen by looking at a test figure decides that figure's verdict: the schedule had "
                   "been shrunk after the printed gain diverged on it, r_max picked on Fig. 8, and the Fig. 6 "
                   "metric replaced after the first one failed"},
        {"item": "training manoeuvre 'line_following' (every controller's tuning)", "paper": "—",
         "ours": "a straight line at 0.3 rad from 14 m off, 150 s",
         "reason": "added after heading steps alone let the ANFSMC search pick gains that spin on the Fig. 8 "
                   "start: informed by a test figure, disclosed here; kept because Figs. 8 and 9 are "
                   "guidance-loop tasks and training needs one, and it is not a path of the paper"},
        {"item": "our Fig. 9 variant started 2 m above the circle (claims marked ours)", "paper": "—",
         "ours": "start [0, 0, z_D - 2 m], everything else as Fig. 9",
         "reason": "Fig. 9 starts at the desired depth, so the time to reach it and the stern movement are the "
                   "same for every controller; 2 m was fixed before the variant was first run"},
        {"item": "printed-gain window K_ψ = 0.5 ... 3 1/s on the Fig. 9 circle", "paper": "—",
         "ours": "a probe on a test figure, reported as such; it decides no verdict",
         "reason": "it shows where the printed horizontal gain follows the circle at all"},
        {"item": "search boxes of the outer gains", "paper": "not stated",
         "ours": ", ".join(f"{x.name} [{x.lo:g}, {x.hi:g}] {x.unit}" for plane in ("vertical", "horizontal")
                           for x in parameter_space("paper_gain", plane)) + " (log scale, start at the centre)",
         "reason": "set before the tuning; a tuned value on a bound is flagged in the tuning table (at the "
                   "study's seed: " + (_on_bounds(frozen, SEEDS[0]) or "none") + ")"},
    ])
    return records
