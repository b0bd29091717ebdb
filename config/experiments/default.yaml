# The default `lqrfl experiment`: every scenario of the paper's arm in config/scenarios.yaml
# (the arms as built, vertical and real_motors, run with --scenarios) with every
# controller, offline on the nonlinear arm (Eq. 9). Keys:
#   scenarios: names in scenarios_file (default: config/scenarios.yaml)
#   controllers: registry names (lqrfl_ros/core/control/registry.py), or mappings
#     {controller: NAME, label: TEXT, OPTION: VALUE...}; feedforward: true labels NAME_ff
#   rates: physics / control / supervisor (Hz), each an integer multiple of the next
#   tau_max: torque limit per joint (N m), the plant node's default; null for none
#   seed: measurement-noise seed, the same for every run (common random numbers)
#   max_duration: optional cap (s) on every scenario's duration
#   arm: optional ArmParams overrides of the model (default: the paper's Table 2)
description: >-
  Every scenario with LQR and LQR-FL on the paper's model and on the exact
  linearization (with and without inverse-dynamics feedforward), the paper-model LQR on
  the fuzzy supervisor's average weights (lqr_flmean), against joint PD and computed
  torque.
scenarios: [table4, quintic, circle, figure_eight, disturbance, noise, payload, boundary]
controllers:
  - lqr_paper
  - lqrfl_paper
  - lqr_flmean
  - lqr_exact
  - lqrfl_exact
  - {controller: lqr_exact, feedforward: true}
  - {controller: lqrfl_exact, feedforward: true}
  - pd
  - computed_torque
rates: {physics: 1000.0, control: 1000.0, supervisor: 100.0}
tau_max: 10.0
seed: 0
