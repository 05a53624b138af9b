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
    from aurv_drake import scenarios
    from aurv_drake.parameters import IDENTIFICATION_ASSUMPTIONS
    from aurv_drake.plant import MODEL_CORRECTIONS
    from aurv_drake.synthesis import PAPER_CORRECTIONS
    from study.conditions import condition_assumptions

    records = [*IDENTIFICATION_ASSUMPTIONS, *MODEL_CORRECTIONS, *PAPER_CORRECTIONS, *scenarios.assumptions(),
               *condition_assumptions()]
    records.extend(_extra_assumptions())
    return [{key: str(record[key]) for key in ("item", "paper", "ours", "reason")} for record in records]


def _extra_assumptions() -> list:
    """The ANFSMC reconstruction, the corrected laws and the tuning (issues 5, 10)."""
    from aurv_drake.anfsmc import ANFSMC_ASSUMPTIONS
    from study.tuning import EVALUATIONS

    from study.tuning import SEEDS, load_frozen, tuned_parameters

    # The library's ANFSMC defaults (first-round tuning) are not what the study runs: its gains
    # come from the equal-budget tuning of each condition.
    records = [r for r in ANFSMC_ASSUMPTIONS if r["item"] not in ("ANFSMC pitch gains", "ANFSMC yaw gains")]
    frozen = load_frozen()
    for condition in ("paper", "realistic"):
        tuned = tuned_parameters(condition, "anfsmc", SEEDS[0], frozen)
        for plane, channel in (("vertical", "pitch"), ("horizontal", "yaw")):
            values = ", ".join(f"{name} = {value:.4g}" for name, value in tuned[plane].items())
            records.append({"item": f"ANFSMC {channel} gains and outer gains, condition '{condition}'",
                            "paper": "not printed", "ours": values,
                            "reason": "python -m study.tuning (the same optimizer, budget, objective and training "
                                      "manoeuvres as every other controller; start at the centre of the search box)"})
    from aurv_drake.corrected import DEFAULT_MAX_YAW_RATE

    records.extend([
        {"item": "proposed_corrected: yaw law (29)", "paper": "r_D = -K_ψ ψ_E (the proof of Theorem 2 drops ψ̇_D, eq. 32)",
         "ours": "r_D = ψ̇_D - K_ψ ψ_E, ψ̇_D = ψ̇_t - d/dt atan(y_f/t / sqrt(χ² + x_f/t²)) from eqs. (20), (35)",
         "reason": "the backstepping step with ψ̇_E = r - ψ̇_D; the sideslip-rate term d/dt atan(v/u) is left out "
                   "(it needs v̇, which is feedthrough from the rudder: an algebraic loop)"},
        {"item": "proposed_corrected: trim feed-forward", "paper": "δ = -K x (eqs. 37, 50)",
         "ours": "δ = δ*(ref) - K (x - x*(ref)), (x*, δ*) the nominal equilibrium consistent with θ_D or r_D",
         "reason": "removes the steady depth offset of the W - B and z_B B terms and the steady-turn rudder/sway "
                   "offset; the added masses of the polytope do not enter an equilibrium, so K and its robust "
                   "certificate are unchanged"},
        {"item": "proposed_corrected: yaw-rate limit of the trim target", "paper": "not stated (no trim)",
         "ours": f"r_D clipped to ±{DEFAULT_MAX_YAW_RATE:g} rad/s inside the trim only",
         "reason": "with the trim the inner loop tracks r_D exactly; the Fig. 8 start asks for 0.35 rad/s, whose "
                   "steady rudder exceeds the ±0.4 rad travel of the open-loop unstable sway-yaw plant (a "
                   "measured choice, see aurv_drake.corrected)"},
    ])
    for condition in ("paper", "realistic"):
        parts = []
        for controller in ("proposed", "proposed_corrected", "paper_gain", "anfsmc"):
            tuned = tuned_parameters(condition, controller, SEEDS[0], frozen)
            parts.append(f"{controller}: K_p = {tuned['vertical']['depth_gain_per_m']:.3g} 1/m, "
                         f"θ_G = {tuned['vertical']['approach_angle_rad']:.3g} rad, "
                         f"K_ψ = {tuned['horizontal']['heading_gain_per_s']:.3g} 1/s")
        records.append({"item": f"outer gains K_p, θ_G (eq. 25), K_ψ (eq. 29) as run, condition '{condition}'",
                        "paper": "not stated", "ours": "; ".join(parts),
                        "reason": "tuned per controller by python -m study.tuning; the scenario defaults listed above "
                                  "(K_p, θ_G, K_ψ) are the library's defaults and the first round's hand choice, "
                                  "used by the robustness study only"})
    records.append({"item": "tuning of every controller (Q/R weights, outer gains K_p, θ_G, K_ψ, ANFSMC gains)",
                    "paper": "not stated (the printed P, Q, R, K only)",
                    "ours": f"the same optimizer, {EVALUATIONS} closed-loop evaluations per plane, the same "
                            "objective and training scenarios (none of Figs. 5-9), per condition; frozen in "
                            "study/tuning_results.json (python -m study.tuning --search)",
                    "reason": "verdicts must not depend on which controller got more tuning effort; the printed "
                              "gain keeps its K and tunes only its outer gains"})
    return records
