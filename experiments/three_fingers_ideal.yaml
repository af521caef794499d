# Three point fingers at 120 degrees around a free cube (ideal backend, no gravity in the model):
# the paper's law for p = 3 robots (its theory is for i = 1..p). The object moves in the fingers'
# plane until the three forces balance, which for this symmetric placement is F1 = F2 = F3. The
# gains are the serial robot's gamma for all three; the geometry is this file's own.
name: three_fingers_ideal
duration_s: 20
backend: {type: ideal}
object:
  shape: {type: box, size_m: [0.05, 0.05, 0.05]}
  position_m: [0, 0.25, 0.1]
  stiffness_n_per_m: 800
robots:
  f1:
    approach_axis: [1, 0, 0]
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [-0.045, 0.25, 0.1]}, {t_s: 2, position_m: [-0.022, 0.25, 0.1]}]}
  f2:
    approach_axis: [-0.5, 0.8660254037844386, 0]
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [0.027075, 0.203104, 0.1]}, {t_s: 2, position_m: [0.015575, 0.223023, 0.1]}]}
  f3:
    approach_axis: [-0.5, -0.8660254037844386, 0]
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [0.027075, 0.296896, 0.1]}, {t_s: 2, position_m: [0.015575, 0.276977, 0.1]}]}
events:
  - {type: push_object, t_s: 12, force_n: [0.3, 0.2, 0], duration_s: 0.4}
# All three forces reach F_r (+-5 %) and return after the push; the bounds are this file's own.
expect:
  grasp_held: {}
  settling: {band_fraction: 0.05, within_s: 10.0}
  recovery: {after_event: push_object.start, band_fraction: 0.05, within_s: 3.0}
  force_error_rms:
    - {window_s: [8.0, 12.0], max_n: 0.02}
