"""Names shared by the robustness study and its figures: controllers, missions, metrics."""

#: Controllers of the Monte Carlo, in table order.
CONTROLLERS = ("proposed", "proposed_corrected", "paper_gain", "lqr", "anfsmc")
#: Missions of the Monte Carlo (scenario names of :mod:`aurv_drake.loops.scenarios`).
MISSIONS = ("fig9_circle_3d", "fig5_depth_steps")
#: Metrics reported per controller (JSON key -> per-draw metric of aurv_drake.fast.monte_carlo).
REPORTED_METRICS = {"cross_track_rms_after_transient_m": "cross_track_rms_after_transient_m", "depth_iae": "depth_iae",
                    "control_energy": "control_energy"}
#: Units and meaning of the reported metrics (for the report and the figures).
METRIC_TEXT = {
    "cross_track_rms_after_transient_m": "cross-track RMS after the transient [m]",
    "depth_iae": "depth IAE ∫|z - z_D| dt [m s]",
    "control_energy": "control energy ∫(δs² + δr²) dt [rad² s]",
    "heading_iae": "heading IAE ∫|ψ - ψ_D| dt [rad s]",
}
