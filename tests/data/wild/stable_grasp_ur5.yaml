# stable_grasp with a UR5 (example-robot-data, URDF unmodified) in the serial arm's place.
# Paper section 6.2 (Figs. 7-9): the five-bar (robot 1) and the 3-DOF arm (robot 2) pinch a
# styrofoam block that they believe is 3 mm from where it is, hold it at F_r = 1 N once its
# support is gone, and are pushed along -x by an unknown force at t = 24 s.
name: stable_grasp_ur5
description: Stable grasp under an external push (paper section 6.2)
duration_s: 40.0
rate_hz: 1000
seed: 7
backend: {type: pybullet, time_step_s: 0.001}
object:
  shape: {type: box, size_m: [0.05, 0.06, 0.06]}   # W = 0.05 m along the grasp axis (x)
  mass_kg: 0.03
  friction: 0.5
  stiffness_n_per_m: 800          # true K_o, unknown to the controllers
  damping_n_s_per_m: 0.5
  position_m: [0.003, 0.25, 0.10]        # true pose ...
  nominal_position_m: [0.0, 0.25, 0.10]  # ... and what the planner believes
robots:
  parallel:
    spec: ../../../robots/five_bar/robot.yaml
    base: {position_m: [-0.24179, 0.25, 0.094], rpy_rad: [0, 0, -1.5707963267948966]}
    approach_axis: [1, 0, 0]
    sensor: {type: flexiforce_a201, range_n: 100.0, full_scale_n: 10.0, cutoff_hz: 30.0, adc_bits: 10}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.00022, alpha: 0.1, stiffness: 1.0}
    motion: {type: joint_pid, kp: [100.0, 100.0], kd: [0.3, 0.3], ki: [100.0, 100.0]}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}                      # home, near the object
        - {t_s: 3.0, position_m: [-0.021, 0.25, 0.10]}   # pinch: separation 42 mm < W
  serial:   # the 3-DOF arm's place, taken by the UR5 (robots/ur5/robot.yaml)
    spec: ../../../robots/ur5/robot.yaml
    base: {position_m: [0.45, 0.25, 0.0]}
    approach_axis: [-1, 0, 0]
    start_position_m: [0.045, 0.25, 0.10]   # home: solved by IK with the tool here
    sensor: {type: flexiforce_a201, range_n: 100.0, full_scale_n: 10.0, cutoff_hz: 30.0, adc_bits: 10}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.001, alpha: 0.1, stiffness: 1.0}
    motion: {type: joint_pid, bandwidth_hz: 10.0, damping_ratio: 1.0}   # gains from the model
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}
        - {t_s: 3.0, position_m: [0.021, 0.25, 0.10]}
events:
  - {type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}
  - {type: push_object, t_s: 24.0, force_n: [-0.6, 0.0, 0.0], duration_s: 0.4}
safety: {max_force_n: 10.0, max_offset_m: 0.02}
