# The real-arm study (make tune, into out/tune_real): the designs below tuned with the same
# trial budget on arms drawn around the real_motors arm (config/robustness/real_arm.yaml:
# vertical, friction, geared rotors, torque lag, delay, encoder), then compared on
# held-out arms of it, by payload and the conditions make tune passes with --by. The keys
# are those of config/tuning/default.yaml; a controllers entry is a registry name or, as
# in a campaign, {controller: NAME, label: L, option: value, ...}: the options are fixed
# in every trial and in the held-out comparison (the ones the tuning sets, q_diag and r,
# or kp and kd, cannot be), the label names the study, the report rows and the directory
# of the best files. Adding a design is one entry: every entry gets this budget.
description: >-
  LQR, LQR-FL, LQI and the fuzzy-tuned LQI on Eq. 9 linearized along the reference, with
  feedforward and gravity compensation, tuned on the real-motors arm, each with 32 trials
  per seed over 3 seeds on its step and its quintic (4 s each) and 4 sampled arms, then
  compared with their untuned selves and LQR on the supervisor's average weights on 36
  other arms. The budget (trials, seeds, arms, the 4 s cap) is what fits about 10 minutes
  on 2 cores for these four designs; each design added adds about a quarter of that.
campaign: robustness/real_arm.yaml
controllers:
  - {controller: lqr_exact, feedforward: true, gravity_compensation: true, label: LQR+g}
  - {controller: lqrfl_exact, feedforward: true, gravity_compensation: true, label: LQR-FL+g}
  - {controller: lqi_exact, feedforward: true, gravity_compensation: true, label: LQI+g}
  - {controller: lqrfl_lqi_exact, feedforward: true, gravity_compensation: true,
     label: LQI-FL+g}
seeds: [0, 1, 2]
trials: 32
batch: 8
sampler: cmaes
max_duration: 4.0
training: {scenarios: [real_motors, real_motors_quintic], first_sample: 0, samples: 4}
held_out:
  scenarios: [real_motors, real_motors_quintic]
  first_sample: 10000
  samples: 36
cost: {itae: 1.0, control_energy: 0.01}
bounds:
  lqr: {q1: [0.01, 1000.0], q2: [0.01, 1000.0], q3: [1.0e-4, 100.0], q4: [1.0e-4, 100.0],
        r: [1.0e-3, 10.0]}
  ratio: [1.01, 100.0]
  inputs: {e_lo: [-3.0, -0.1], e_hi: [0.1, 3.0], de_lo: [-6.0, -0.2], de_hi: [0.2, 6.0]}
  pd: {kp1: [1.0, 10000.0], kp2: [1.0, 10000.0], kd1: [0.1, 1000.0], kd2: [0.1, 1000.0]}
  computed_torque: {kp1: [1.0, 10000.0], kp2: [1.0, 10000.0], kd1: [0.1, 1000.0],
                    kd2: [0.1, 1000.0]}
