# Fig. 5: depth steps of Section 5 (vertical plane).
# Defaults of aurv_drake.loops.scenarios (paper values from aurv_drake.model.paper, the rest documented
# assumptions); edit and load with aurv_drake.loops.scenarios.load_scenario(path).
scenario: fig5_depth_steps
speed_m_s: 2.0
fins:
  max_angle_rad: 0.4
  max_rate_rad_s: 0.2
  time_constant_s: 0.5
integrator:
  scheme: runge_kutta3
  target_accuracy: 1.0e-05
  max_step_s: 0.5
  sample_period_s: 0.5
bounds:
  max_abs_pitch_rad: 1.3962634015954636
  min_depth_m: -5.0
  max_depth_m: 200.0
  max_abs_rate_rad_s: 2.0
duration_s: 600.0
depth_steps:
- - 0.0
  - 200.0
  - 4.0
- - 200.0
  - 400.0
  - 8.0
- - 400.0
  - 600.0
  - 6.0
initial_depth_m: 0.0
approach_angle_rad: 0.35
depth_gain_per_m: 0.2
settling_band_m: 0.1
transient_s: 60.0
