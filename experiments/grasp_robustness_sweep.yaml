# The paper's robustness claim on the robots themselves: stable_grasp's true object stiffness
# from 0.3x to 3x nominal (800 N/m) against the block's position error along the grasp axis,
# -5 ... +5 mm from where the planner believes it (the base file's own 3 mm error included).
# Physics engines: `coopgrasp sweep experiments/grasp_robustness_sweep.yaml --backend mujoco -j 2`
# (or without --backend: the base file's pybullet).
name: grasp_robustness
base: stable_grasp.yaml
overrides:
  - duration_s=25
  - "events=[{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}]"
axes:
  - {path: object.stiffness_n_per_m, values: [0.3, 0.6, 1.0, 2.0, 3.0], scale: 800.0, label: stiffness_n_per_m}
  - {path: "object.position_m[0]", linspace: {start: -0.005, stop: 0.005, num: 5}, label: position_m}
mode: grid
seed: 0
keep_logs: false
