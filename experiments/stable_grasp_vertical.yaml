# stable_grasp in a vertical plane: the same robots, block, gains, calibrated sensors and push,
# the whole scene turned 90 degrees about the grasp axis (x) and lifted 0.3 m, so the robots'
# plane is the world's x-z plane and gravity loads their joints (in stable_grasp the plane is
# horizontal and the joint PIDs carry no gravity). The joint PIDs add Pinocchio's gravity torque
# (gravity_compensation: true), as the paper's motion controller would need in this plane;
# the block (6 x 6 cm across the grasp axis) looks the same turned.
#
# What changes: each link's weight now acts in the plane, so without compensation the PID's
# integral would carry it (a slower, sagging motion); with it the fingertips follow X_c as in
# the horizontal plane, and the grasp, the forces and H < W are claimed as in stable_grasp
# (seed 7: settling 11.5/11.6 s, recovery 0.42 s, true force 0.994/0.995 N at the end). The
# block slips 0.19 mm after its support goes, between 3 and 8 s while the forces settle (then
# creeps 0.04 mm more by the end; the push adds 0.002 mm). The push is harder on the contacts:
# the serial arm's reaches the edge of its cone at its onset (100 %, 86 % in the horizontal
# plane).
# The base poses are stable_grasp's turned about the line y = 0.25, z = 0.10 and lifted: this
# file's assumption, like the rest of stable_grasp's geometry.
name: stable_grasp_vertical
description: Stable grasp under an external push, robots in a vertical plane (gravity loads the joints)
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
  position_m: [0.003, 0.25, 0.40]        # true pose ...
  nominal_position_m: [0.0, 0.25, 0.40]  # ... and what the planner believes
# The FlexiForce's errors stay at the data sheet's bounds (linearity 3 % FS, hysteresis 4.5 %,
# drift 5 % per decade); the lab calibrates each sensor before the run as Tekscan's guide says
# (sensors/calibration.py): condition it (4 x 110 % of the largest load), then dead weights
# around F_r, each pressed on its own from below and from above (the mean is the middle of the
# hysteresis loop) and held 20 s (a stated hold, the middle of the 5-120 s holds a lab runs on
# a log scale), a quadratic fit, re-zeroed unloaded. Simulated, the procedure runs once on the
# sensor model and is cached; on hardware `coopgrasp calibrate` runs it with real weights and
# prints the `fit:` to paste here. These numbers are this file's assumptions (the paper does
# not describe its calibration). Without `calibration:` the true force settles about 15 %
# below F_r (the bias the uncalibrated element reads).
robots:
  parallel:
    spec: ../robots/five_bar/robot.yaml
    base: {position_m: [-0.24179, 0.256, 0.40], rpy_rad: [0.7853981633974483, 1.5707963267948966, -0.7853981633974483]}
    approach_axis: [1, 0, 0]
    sensor:
      type: flexiforce_a201
      range_n: 100.0        # the A201's rated range (paper: 0-100 N)
      full_scale_n: 15.0    # op-amp gain: 15 N at V_ref (this file's assumption; calibrated
                            # it reads up to ~16 N, above safety.max_force_n)
      cutoff_hz: 30.0       # analog RC low-pass (this file's assumption)
      adc_bits: 10
      calibration: {procedure: {loads_n: [0.5, 1.0, 1.5, 2.0], hold_s: 20.0, degree: 2}}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.00022, alpha: 0.1, stiffness: 1.0}
    motion: {type: joint_pid, kp: [100.0, 100.0], kd: [0.3, 0.3], ki: [100.0, 100.0], gravity_compensation: true}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}                      # home, near the object
        - {t_s: 3.0, position_m: [-0.021, 0.25, 0.40]}   # pinch: separation 42 mm < W
  serial:
    spec: ../robots/planar_3r/robot.yaml
    base: {position_m: [0.30311, 0.25, 0.42152], rpy_rad: [-1.5707963267948966, 0.0, 3.141592653589793]}
    approach_axis: [-1, 0, 0]
    sensor:
      type: flexiforce_a201
      range_n: 100.0        # the A201's rated range (paper: 0-100 N)
      full_scale_n: 15.0    # op-amp gain: 15 N at V_ref (this file's assumption; calibrated
                            # it reads up to ~16 N, above safety.max_force_n)
      cutoff_hz: 30.0       # analog RC low-pass (this file's assumption)
      adc_bits: 10
      calibration: {procedure: {loads_n: [0.5, 1.0, 1.5, 2.0], hold_s: 20.0, degree: 2}}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.001, alpha: 0.1, stiffness: 1.0}
    motion: {type: joint_pid, kp: [100.0, 60.0, 4.0], kd: [1.2, 0.4, 0.03], ki: [100.0, 60.0, 4.0], gravity_compensation: true}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}
        - {t_s: 3.0, position_m: [0.021, 0.25, 0.40]}
events:
  - {type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}
  - {type: push_object, t_s: 24.0, force_n: [-0.6, 0.0, 0.0], duration_s: 0.4}
safety: {max_force_n: 10.0, max_offset_m: 0.02}
# What a run must show (checked at the end of `coopgrasp run` and by `coopgrasp report`). The
# paper's claims (section 6.2): the grasp holds, the forces return to F_r after the push, and
# H < W while holding. The bounds on time, peak and RMS are this file's own (the paper gives
# no numbers for them), set with margin over seeds 1-7.
expect:
  grasp_held: {}                         # the block never drops (paper: a stable grasp)
  settling: {band_fraction: 0.05, within_s: 15.0}   # F within +-5 % of F_r before the push
  recovery: {after_event: push_object.start, band_fraction: 0.05, within_s: 3.0}  # paper Fig. 8
  separation_below_width: {}             # paper Fig. 9: H < W
  peak_force: {max_n: 5.0}               # first contact overshoots (3.00 N at seed 7)
  force_error_rms:
    - {window_s: [20.0, 24.0], max_n: 0.02}   # measured force error before the push
  # what the block feels, with the calibrated sensors: the mean true force within +-3 % of F_r
  # before the push and at the end (uncalibrated, it sits about 18 % low)
  true_force: {windows_s: [[22.0, 24.0], [35.0, 40.0]], tolerance_fraction: 0.03}
  # (no friction-margin claim here: at the push the serial arm's contact reaches the edge of
  # its cone, 100 % at 24.01 s, and the block is held; in the horizontal plane the same push
  # uses 86 % of it. The 0.19 mm slip is earlier, at 3-8 s. The report's friction_cone.png
  # shows both.)
