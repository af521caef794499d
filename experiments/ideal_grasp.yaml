# The paper's own model (its sections 2.3-2.4) on the ideal backend: two point fingers with the
# paper's gains pinch a block from X_d separated 40 mm (W = 50 mm); an unknown push at 24 s.
# The fast reference of the tests and the robustness sweep (17-25x real time with and without the
# log: docs/simulation.md, "Speed", says when and where that was measured).
name: ideal_grasp
duration_s: 40
backend: {type: ideal}
object:
  position_m: [0, 0.25, 0.1]
  stiffness_n_per_m: 800
robots:
  parallel:
    approach_axis: [1, 0, 0]
    controller: {type: optimal_admittance, gamma: 0.00022}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [-0.04, 0.25, 0.1]}, {t_s: 2, position_m: [-0.02, 0.25, 0.1]}]}
  serial:
    approach_axis: [-1, 0, 0]
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [0.04, 0.25, 0.1]}, {t_s: 2, position_m: [0.02, 0.25, 0.1]}]}
events:
  - {type: push_object, t_s: 24, force_n: [-0.6, 0, 0], duration_s: 0.4}
# The paper's claims on its own model: settle to F_r, recover after the push, H < W. The time
# bounds are this file's own.
expect:
  grasp_held: {}
  settling: {band_fraction: 0.05, within_s: 12.0}
  recovery: {after_event: push_object.start, band_fraction: 0.05, within_s: 2.0}
  separation_below_width: {}
  force_error_rms:
    - {window_s: [20.0, 24.0], max_n: 0.005}
