# Three robots around a cylinder (paper section 2: its law is for p robots, i = 1..p): three
# 3-DOF planar arms (robots/planar_3r) at 120 degrees in a horizontal plane pinch an upright
# 5 cm styrofoam-like cylinder that they believe is 3 mm from where it is, and hold it against
# gravity by friction once its support is withdrawn. The force balance makes the three forces
# equal (the balanced force set of three fingers at 120 degrees is (1, 1, 1)), and they decay
# with the mean gain (control/admittance.py grasp_time_constants_s).
#
# Everything here is this file's own assumption (the paper's experiments have two robots): the
# cylinder (radius 25 mm, height 60 mm, 0.03 kg, mu = 0.5, K_o = 800 N/m), the arms' base poses
# (stable_grasp's serial arm turned about the cylinder's nominal axis by 0, 120 and 240
# degrees), the serial arm's gains and PID for all three, the calibrated sensors, the plane
# (horizontal: gravity along the cylinder's axis, across every contact's normal).
name: three_finger
description: Three 3-DOF arms at 120 degrees hold a cylinder against gravity (pybullet)
duration_s: 20.0
rate_hz: 1000
seed: 7
backend: {type: pybullet, time_step_s: 0.001}
object:
  shape: {type: cylinder, radius_m: 0.025, height_m: 0.06}
  mass_kg: 0.03
  friction: 0.5
  stiffness_n_per_m: 800          # true K_o, unknown to the controllers
  damping_n_s_per_m: 0.5
  position_m: [0.003, 0.25, 0.10]        # true pose ...
  nominal_position_m: [0.0, 0.25, 0.10]  # ... and what the planner believes
robots:
  f1:
    spec: ../robots/planar_3r/robot.yaml
    base: {position_m: [0.30311, 0.27152, 0.1], rpy_rad: [0, 0, 3.141592653589793]}
    approach_axis: [-1.0, 0.0, 0.0]
    sensor:
      type: flexiforce_a201
      full_scale_n: 15.0    # calibrated, it reads up to ~16 N (above safety.max_force_n)
      calibration: {procedure: {loads_n: [0.5, 1.0, 1.5, 2.0], hold_s: 20.0, degree: 2}}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.001, alpha: 0.1, stiffness: 1.0}
    motion: {type: joint_pid, kp: [100.0, 60.0, 4.0], kd: [1.2, 0.4, 0.03], ki: [100.0, 60.0, 4.0]}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}
        - {t_s: 3.0, position_m: [0.021, 0.25, 0.1]}   # 21 mm from the nominal axis: 4 mm into it
  f2:
    spec: ../robots/planar_3r/robot.yaml
    base: {position_m: [-0.170192, 0.501741, 0.1], rpy_rad: [0, 0, -1.0471975511965976]}
    approach_axis: [0.5, -0.8660254037844386, 0.0]
    sensor:
      type: flexiforce_a201
      full_scale_n: 15.0    # calibrated, it reads up to ~16 N (above safety.max_force_n)
      calibration: {procedure: {loads_n: [0.5, 1.0, 1.5, 2.0], hold_s: 20.0, degree: 2}}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.001, alpha: 0.1, stiffness: 1.0}
    motion: {type: joint_pid, kp: [100.0, 60.0, 4.0], kd: [1.2, 0.4, 0.03], ki: [100.0, 60.0, 4.0]}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}
        - {t_s: 3.0, position_m: [-0.0105, 0.268187, 0.1]}   # 21 mm from the nominal axis: 4 mm into it
  f3:
    spec: ../robots/planar_3r/robot.yaml
    base: {position_m: [-0.132918, -0.023261, 0.1], rpy_rad: [0, 0, 1.0471975511965976]}
    approach_axis: [0.5, 0.8660254037844386, 0.0]
    sensor:
      type: flexiforce_a201
      full_scale_n: 15.0    # calibrated, it reads up to ~16 N (above safety.max_force_n)
      calibration: {procedure: {loads_n: [0.5, 1.0, 1.5, 2.0], hold_s: 20.0, degree: 2}}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.001, alpha: 0.1, stiffness: 1.0}
    motion: {type: joint_pid, kp: [100.0, 60.0, 4.0], kd: [1.2, 0.4, 0.03], ki: [100.0, 60.0, 4.0]}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}
        - {t_s: 3.0, position_m: [-0.0105, 0.231813, 0.1]}   # 21 mm from the nominal axis: 4 mm into it
events:
  - {type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}
safety: {max_force_n: 10.0, max_offset_m: 0.02}
# The claims of p fingers (issue 18): every force at F_r +- 5 %, the cylinder held against
# gravity; the bounds are this file's own.
expect:
  grasp_held: {}
  settling: {band_fraction: 0.05, within_s: 15.0}
  true_force: {windows_s: [[15.0, 20.0]], tolerance_fraction: 0.05}
  force_error_rms:
    - {window_s: [15.0, 20.0], max_n: 0.03}
  friction_margin: {min_margin: 0.05}
