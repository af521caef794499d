# Paper section 6.3 (Figs. 10-12): grasp the block, then carry it along a synchronized sinusoid
# in x while the admittance controllers hold the grasp force at F_r = 1 N.
#
# As in the paper, the robots follow the synchronized sinusoid from the start, before contact
# ("before the object contact time t = 4 s, the robots follow their trajectories accurately"):
# the pinch is slow enough (7 s) that the fingers touch the block at about 4 s, and the block
# goes along once the support is withdrawn. The force error is judged over the transport
# after the forces have converged (20-40 s).
#
# The paper gives the block, F_r, the gains and a synchronized sinusoid along x; this file's
# own assumptions are those of stable_grasp.yaml (geometry, K, K_o, position error, sensor,
# horizontal plane) and the sinusoid's amplitude (15 mm), frequency (0.05 Hz) and fade-in.
name: transport
description: Cooperative transport along a synchronized sinusoid (paper section 6.3)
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
      type: sum
      terms:
        - type: waypoints
          points:
            - {t_s: 0.0, at: start}                          # home, near the object
            - {t_s: 7.0, position_m: [-0.021, 0.25, 0.10]}   # pinch: separation 42 mm < W
        - {type: sinusoid, axis: [1, 0, 0], amplitude_m: 0.015, frequency_hz: 0.05, start_s: 0.0, ramp_s: 2.0}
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
      type: sum
      terms:
        - type: waypoints
          points:
            - {t_s: 0.0, at: start}
            - {t_s: 7.0, position_m: [0.021, 0.25, 0.10]}
        - {type: sinusoid, axis: [1, 0, 0], amplitude_m: 0.015, frequency_hz: 0.05, start_s: 0.0, ramp_s: 2.0}
events:
  - {type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}
safety: {max_force_n: 10.0, max_offset_m: 0.02}
# The paper's claims (section 6.3): the grasp holds while the block is carried, the force
# errors converge while tracking (Fig. 11), H < W (Fig. 12). Bounds are this file's own (seed
# 7: contact at 3.92 s, settled at 15.3 s, RMS over 20-40 s 0.007 N measured, 0.013 N true).
expect:
  grasp_held: {}
  settling: {band_fraction: 0.05, within_s: 20.0}
  separation_below_width: {}
  peak_force: {max_n: 5.0}
  force_error_rms:   # over the transport after convergence
    - {window_s: [20.0, 40.0], max_n: 0.02, signal: measured}
    - {window_s: [20.0, 40.0], max_n: 0.03, signal: "true"}
  friction_margin: {min_margin: 0.05}
