# The paper's robustness claim as a map: true object stiffness from 0.2x to 5x nominal (800 N/m)
# against the object's position error along the grasp axis, -10 ... +10 mm, on the ideal backend
# (the paper's own model). `coopgrasp sweep experiments/robustness_sweep.yaml --workers 2`
name: robustness
base: ideal_grasp.yaml
overrides:
  - duration_s=15
  - events=[]          # no push: the map is about first contact, settling and the force limit
  - expect.recovery=null   # ... so the base's claim of a recovery after the push does not apply
axes:
  - {path: object.stiffness_n_per_m, linspace: {start: 0.2, stop: 5.0, num: 10}, scale: 800.0, label: stiffness_n_per_m}
  - {path: "object.position_m[0]", linspace: {start: -0.010, stop: 0.010, num: 10}, label: position_error_m}
mode: grid
seed: 0
keep_logs: false
