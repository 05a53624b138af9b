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
#: The same typeset for the figures' axes (matplotlib mathtext).
METRIC_AXIS_LABELS = {
    "cross_track_rms_after_transient_m": "cross-track RMS after the transient [m]",
    "depth_iae": r"depth IAE $\int|z - z_D|\,dt$ [m s]",
    "control_energy": r"control energy $\int(\delta_s^2 + \delta_r^2)\,dt$ [rad$^2$ s]",
    "heading_iae": r"heading IAE $\int|\psi - \psi_D|\,dt$ [rad s]",
}
