# Paper section 6.2 (Figs. 7-9): the five-bar (robot 1) and the 3-DOF arm (robot 2) pinch a
# styrofoam block that they believe is 3 mm from where it is, hold it at F_r = 1 N once its
# support is gone, and are pushed along -x by an unknown force at t = 24 s.
#
# From the paper: the block (6 x 6 x 5 cm, 0.03 kg, mu = 0.5, which the paper assumes for
# plastic-styrofoam), F_r = 1 N, the gains gamma (0.00022 parallel, 0.001 serial) and alpha = 0.1, a push along -x at about 24 s,
# the joint PID motion controller. This file's own assumptions (the paper does not give them):
# the robots' geometry and base poses (robots/generate_robots.py), K = 1 (only gamma K
# matters), the true K_o = 800 N/m and its 0.5 N s/m damping, the 3 mm position error, the
# push's size and length (0.6 N for 0.4 s), the sensor's 10 N full scale, 30 Hz filter and
# calibration, the PID gains, and the task plane: horizontal (gravity along -z pulls the block
# out of the grasp and does not load the joints; experiments/stable_grasp_vertical.yaml puts
# the plane vertical).
name: stable_grasp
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
    base: {position_m: [-0.24179, 0.25, 0.094], rpy_rad: [0, 0, -1.5707963267948966]}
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
    motion: {type: joint_pid, kp: [100.0, 100.0], kd: [0.3, 0.3], ki: [100.0, 100.0]}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}                      # home, near the object
        - {t_s: 3.0, position_m: [-0.021, 0.25, 0.10]}   # pinch: separation 42 mm < W
  serial:
    spec: ../robots/planar_3r/robot.yaml
    base: {position_m: [0.30311, 0.27152, 0.10], rpy_rad: [0, 0, 3.141592653589793]}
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
    motion: {type: joint_pid, kp: [100.0, 60.0, 4.0], kd: [1.2, 0.4, 0.03], ki: [100.0, 60.0, 4.0]}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}
        - {t_s: 3.0, position_m: [0.021, 0.25, 0.10]}
events:
  - {type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}
  - {type: push_object, t_s: 24.0, force_n: [-0.6, 0.0, 0.0], duration_s: 0.4}
safety: {max_force_n: 10.0, max_offset_m: 0.02}
# What a run must show (checked at the end of `coopgrasp run` and by `coopgrasp report`). The
# paper's claims (section 6.2): the grasp holds, the forces return to F_r after the push, and
# H < W while holding. The bounds on time, peak and RMS are this file's own (the paper gives
# no numbers for them), set with margin over seeds 1-7.
# What the controllers do not know (the paper's point: robust to the object's unknown stiffness
# and position). The claims below hold over these ranges (docs/claims.md); the ranges are this
# file's own. tau, the slowest closed-form time constant, is (1 + alpha G_mean K_o) /
# (G_mean K_o) with G_mean = (0.00022 + 0.001) / 2: 4.20 s at 400 N/m, 2.15 s at 800, 1.12 s at
# 1600 (pybullet's contact is the block's own K_o: the fingertips set no contact stiffness).
uncertain:
  stiffness_n_per_m: [400, 1600]   # K_o from half to twice the nominal 800 N/m
  position_error_m: 0.003          # the block is 3 mm from where the planner believes it
expect:
  grasp_held: {}                         # (or `true`) the block never drops (paper: a stable grasp)
  # F within +-5 % of F_r before the push, 5 tau (tau at the softest K_o) after both fingers
  # touch: a first-order error decays into the band in tau ln(E_0 / 0.05 F_r), 3.0 tau from
  # E_0 = F_r, and the approach moves X_d on for 1.2 s after contact; measured 3.5 tau at
  # 400 N/m (14.8 s after contact), 9.7 s at 800 and 5.9 s at 1600 (5.3 of its own tau, 1.4 of
  # the claim's). 5 tau = 21 s puts the bound (22.8 s) before the push at 24 s.
  settling: {band_fraction: 0.05, within_time_constants: 5.0}
  # back in the band after the push (paper Fig. 8) within 1 tau (4.2 s at 400 N/m), the time
  # an error of e x the band takes to decay into it; measured 0.41-0.46 s at 400-1600 N/m on
  # pybullet and MuJoCo (the integral has taken up most of the push by the time it ends)
  recovery: {after_event: push_object.start, band_fraction: 0.05, within_time_constants: 1.0}
  separation_below_width: {}             # paper Fig. 9: H < W
  peak_force: {max_n: 5.0}               # first contact overshoots (3.00 N measured, 3.27 N
                                         # true at seed 7; 4.72 N at K_o = 1600 N/m)
  force_error_rms:
    - {window_s: [20.0, 24.0], max_n: 0.02}   # measured force error before the push
  # what the block feels, with the calibrated sensors: the mean true force within +-3 % of F_r
  # before the push and at the end (uncalibrated, it sits about 18 % low)
  true_force: {windows_s: [[22.0, 24.0], [35.0, 40.0]], tolerance_fraction: 0.03}
  friction_margin: {min_margin: 0.05}    # no contact uses more than 95 % of its cone (86 % at
                                         # the push, seed 7)
