# Paper section 6.2 on real robots (or on `coopgrasp emulate`, which puts two boards that speak
# docs/hardware-protocol.md on ptys linked at the ports below, with pybullet behind them):
#
#   coopgrasp emulate experiments/stable_grasp_hw.yaml --robot parallel &   # one board each,
#   coopgrasp emulate experiments/stable_grasp_hw.yaml --robot serial &     # like real ones
#   coopgrasp run experiments/stable_grasp_hw.yaml
#
# (one `coopgrasp emulate` for both boards simulates one world, the block free on its support,
# but answers later: on two cores expect late ticks, see docs/hardware.md)
#
# The same experiment as stable_grasp.yaml but for `backend:` and each robot's `driver:`. With
# your own boards, set each `port:` to its device (e.g. /dev/ttyACM0) and the encoder and force
# calibration to yours. Nothing on this side can withdraw the support or push the block: you do
# (there are no events). The loop runs at 1 kHz on the wall clock: the host's work (~0.2 ms
# with the native control path) and a wire round trip at 2 Mbaud (~0.23 ms) fit in 1 ms. A
# board answers each command at once with the state it sampled as the command arrived, then
# applies it, so the state a tick uses is about one period old (as on any real bus); the
# emulated boards do the same (docs/hardware.md).
# The joint PID gains are half of stable_grasp.yaml's (tuned in simulation, where the state
# has no delay): with a board's one-period delay the halved gains hold the 3-DOF arm's last
# joint at 1 kHz; at 500 Hz (a 2 ms delay and a torque held 2 ms) no gains tried held it.
name: stable_grasp_hw
description: Stable grasp on the hardware backend (paper section 6.2)
duration_s: 40.0
rate_hz: 1000
seed: 7
backend:
  type: hardware
  # (the defaults, spelled out) better a late tick than a PID on a stale state: the 3-DOF
  # arm's third joint does not tolerate a few ticks of delay in a row
  reply_wait_fraction: 5.0
  link_timeout_s: 0.05   # as long as the force may be stale (sensor_timeout_s)
  emulator: {type: pybullet, time_step_s: 0.001}  # what `coopgrasp emulate` simulates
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
    spec: ../robots/five_bar/robot.yaml
    base: {position_m: [-0.24179, 0.25, 0.094], rpy_rad: [0, 0, -1.5707963267948966]}
    approach_axis: [1, 0, 0]
    sensor: {type: flexiforce_a201, range_n: 100.0, full_scale_n: 10.0, cutoff_hz: 30.0, adc_bits: 10}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.00022, alpha: 0.1, stiffness: 1.0}
    driver:
      type: serial
      port: /tmp/coopgrasp/parallel.tty   # coopgrasp emulate links its pty here
      baud: 2000000
      counts_per_rev: 4000                # 1000 ppr optical encoders, quadrature
      gear_ratio: [19, 19]
      force_calibration: {adc_counts: [0, 1023], force_n: [0.0, 10.0]}
    motion: {type: joint_pid, kp: [50.0, 50.0], kd: [0.15, 0.15], ki: [50.0, 50.0]}  # half of stable_grasp.yaml's
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}                      # home, near the object
        - {t_s: 3.0, position_m: [-0.021, 0.25, 0.10]}   # pinch: separation 42 mm < W
  serial:
    spec: ../robots/planar_3r/robot.yaml
    base: {position_m: [0.30311, 0.27152, 0.10], rpy_rad: [0, 0, 3.141592653589793]}
    approach_axis: [-1, 0, 0]
    sensor: {type: flexiforce_a201, range_n: 100.0, full_scale_n: 10.0, cutoff_hz: 30.0, adc_bits: 10}
    controller: {type: optimal_admittance, force_ref_n: 1.0, gamma: 0.001, alpha: 0.1, stiffness: 1.0}
    driver:
      type: serial
      port: /tmp/coopgrasp/serial.tty
      baud: 2000000
      counts_per_rev: 4000
      gear_ratio: [19, 19, 19]
      force_calibration: {adc_counts: [0, 1023], force_n: [0.0, 10.0]}
    motion: {type: joint_pid, kp: [50.0, 30.0, 2.0], kd: [0.6, 0.2, 0.015], ki: [50.0, 30.0, 2.0]}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0.0, at: start}
        - {t_s: 3.0, position_m: [0.021, 0.25, 0.10]}
events: []   # on hardware, the support and the push are yours
safety:
  max_force_n: 10.0
  max_offset_m: 0.02
  # late ticks are counted by the boards' own clocks (a command a board applied for more than
  # 1.5 periods): real boards' clocks are real time, so the default of 10 in a row stops a loop
  # that falls behind them; an emulated board's physics waits for the next command, so a late
  # host does not make it late (docs/hardware.md)
  max_consecutive_overruns: 10
# On hardware only the measured forces are known (no true force, no object pose, so no H
# either): the grasp is judged by contact (analysis/grasp.py), the forces by the sensors.
# Bounds are this file's own.
expect:
  grasp_held: {}
  # the boards' 10-bit ADC settles the clamped block in about 15.5 s (the five-bar in 40 s
  # runs on two emulators: 15.4-15.9 s at 500 Hz before the boards answered at once, 15.7 s
  # at 1 kHz since; the arm 7.4-7.5 s), so a 15 s bound failed most runs: 20 s
  settling: {band_fraction: 0.05, within_s: 20.0}
