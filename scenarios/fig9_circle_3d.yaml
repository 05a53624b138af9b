# Fig. 9: the 3D circle mission of Section 5.2 (both planes, vehicle model).
# Defaults of aurv_drake.loops.scenarios (paper values from aurv_drake.model.paper, the rest documented
# assumptions); edit and load with aurv_drake.loops.scenarios.load_scenario(path).
scenario: fig9_circle_3d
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
radius_m: 100.0
circle_rate: 0.01
depth_m: 10.0
start_xyz_m:
- 0.0
- 0.0
- 10.0
initial_heading_rad: 0.0
initial_path_parameter: 0.0
look_ahead_m: 10.0
approach_angle_rad: 0.35
depth_gain_per_m: 0.2
heading_gain_per_s: 0.5
heading_rate_feedforward: false
transient_s: 150.0
