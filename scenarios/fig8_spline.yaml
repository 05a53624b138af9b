# Fig. 8: the quartic path of Table 4 (horizontal plane).
# Defaults of aurv_drake.loops.scenarios (paper values from aurv_drake.model.paper, the rest documented
# assumptions); edit and load with aurv_drake.loops.scenarios.load_scenario(path).
scenario: fig8_spline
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
duration_s: 200.0
x_coefficients:
- 0.0
- 0.81
- -0.018
- 1.3e-05
- 1.7e-06
y_coefficients:
- 0.0
- 0.52
- -5.0e-05
- 0.00013
- 1.2e-07
start_xy_m:
- 10.0
- -5.0
initial_heading_rad: 0.5707132601893592
initial_path_parameter: 0.0
look_ahead_m: 10.0
heading_gain_per_s: 0.5
heading_rate_feedforward: false
transient_s: 60.0
