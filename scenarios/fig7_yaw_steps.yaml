# Fig. 7: heading steps (horizontal plane).
# Defaults of aurv_drake.loops.scenarios (paper values from aurv_drake.model.paper, the rest documented
# assumptions); edit and load with aurv_drake.loops.scenarios.load_scenario(path).
scenario: fig7_yaw_steps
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
heading_steps:
- - 0.0
  - 200.0
  - 0.5
- - 200.0
  - 400.0
  - 1.0
- - 400.0
  - 600.0
  - 0.75
initial_heading_rad: 0.0
heading_gain_per_s: 0.5
settling_band_rad: 0.02
transient_s: 60.0
