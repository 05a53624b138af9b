# Fig. 9 in the configuration in which the paper's printed horizontal gain
# (aurv_drake.model.paper.HORIZONTAL["K"]) follows the circle: the paper's stated actuator
# (ideal fins: fin angle = saturated command, |δ| <= 0.4 rad, the study's condition
# "paper") and K_psi = 2 1/s.  The rudder stays within its 0.4 rad travel; the final
# cross-track error is about 0.05 m.  The window is narrow: K_psi = 1 or 3 diverges, and
# so does K_psi = 2 behind the 0.5 s, 0.2 rad/s servo of the "realistic" condition (the
# servo's lag, not the rudder's travel, is what breaks the printed gain).
# Unlisted fields keep their defaults.
scenario: fig9_circle_3d
heading_gain_per_s: 2.0
fins:
  max_angle_rad: 0.4
  max_rate_rad_s: null
  time_constant_s: null
