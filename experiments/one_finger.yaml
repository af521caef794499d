# One finger against a fixed object (ideal backend): the closed form of docs/design.md section 1,
# E(t) = E(0+) exp(-t/tau), tau = (1 + alpha G K_o) / (G K_o). The gain and stiffness are this
# file's own choices (G = gamma K = 0.001 m/(N s), K_o = 800 N/m: tau = 1.35 s), not the paper's.
name: one_finger
duration_s: 15
backend: {type: ideal, object_fixed: true}
object:
  position_m: [0, 0.25, 0.1]
  stiffness_n_per_m: 800
robots:
  finger:
    approach_axis: [1, 0, 0]
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [-0.04, 0.25, 0.1]}, {t_s: 2, position_m: [-0.026, 0.25, 0.1]}]}
# The closed form settles in about 4 tau (5.4 s) after the contact at ~1.3 s.
expect:
  settling: {band_fraction: 0.05, within_s: 9.0}
  force_error_rms:
    - {window_s: [12.0, 15.0], max_n: 0.005}
