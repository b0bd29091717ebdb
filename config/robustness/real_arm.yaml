# The real-arm campaign: arms drawn around the arm of config/scenarios.yaml's real_motors
# (vertical, with the friction, rotor inertias and gears identified on double_pendulum's
# design C.0, and its drive: a torque lag, a measurement delay, an encoder), on its step and
# on a moving reference on the same arm (real_motors_quintic). The tuning study of
# config/tuning/real_arm.yaml draws its training and held-out arms from it. The keys are
# those of config/robustness/default.yaml; every parameter below is drawn around the
# scenario's own value (its arm and drive; gravity and gears are as built, not drawn).
description: >-
  LQR and LQR-FL on Eq. 9 linearized along the reference with feedforward, the joint PD
  and computed torque, on vertical arms around real_motors whose masses, centres of mass,
  inertias, friction and rotor inertias differ from the model, carrying an unknown
  payload, with a torque lag and delay drawn around the servo's, noisy measurements and a
  torque pulse.
samples: 200
seed: 0
chunk_size: 200
scenarios: [real_motors, real_motors_quintic]
controllers:
  - {controller: lqr_exact, feedforward: true}
  - {controller: lqrfl_exact, feedforward: true}
  - pd
  - computed_torque
rates: {physics: 1000.0, control: 1000.0, supervisor: 100.0}
tau_max: 10.0
overlay_samples: 40
uncertain:
  m1: "+/- 20 %"
  m2: "+/- 20 %"
  l1: "+/- 2 %"
  l2: "+/- 2 %"
  r1: "+/- 10 %"
  r2: "+/- 10 %"
  iz1: "+/- 30 %"
  iz2: "+/- 30 %"
  payload: [0.0, 0.1, 0.2]
  noise_q_deg: {uniform: [0.0, 0.1]}
  noise_dq_deg: {uniform: [0.0, 0.5]}
  disturbance_torque: {uniform: [-0.5, 0.5]}
  disturbance_start: {uniform: [1.5, 2.5]}
  disturbance_duration: 0.2
  b1: "+/- 50 %"
  b2: "+/- 50 %"
  fc1: "+/- 50 %"
  fc2: "+/- 50 %"
  ir1: "+/- 20 %"
  ir2: "+/- 20 %"
  torque_lag: {uniform: [0.001, 0.004]}
  delay_steps: [1, 2, 3]
success:
  final_error_deg: 1.0
  max_saturation_pct: 10.0
  divergence_deg: 180.0
  min_success_pct: 95.0
compare:
  by: [payload, fc1, torque_lag]
  bins: 3
  pairs: [[lqrfl_exact_ff, lqr_exact_ff]]
