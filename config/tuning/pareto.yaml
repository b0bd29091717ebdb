# The default Pareto front (make pareto): the paper-model LQR tuned for two objectives at
# once, tracking error (ITAE) and control energy, and LQR-FL tuned for the cost with the
# same trial budget; the fixed-weight front on the held-out arms, per scenario and payload,
# against LQR-FL's points (doc/tuning.md, "Pareto front"). The keys of
# config/tuning/default.yaml, and:
#   objectives: two campaign metrics; the studies of the fixed-weight controllers (lqr_*,
#     pd, computed_torque) minimize both, those of LQR-FL the cost. The sampler must take
#     several objectives: tpe or nsga2 (population = batch). Keys of default.yaml:
#   campaign: the robustness campaign file (relative to config/ or to this file) whose
#     arm distribution (uncertain), rates, tau_max and success.divergence_deg apply
#   controllers: what to tune (lqr_*, lqrfl_*, pd, computed_torque): registry names, or
#     entries as in a campaign, {controller: NAME, label: L, option: value, ...}, whose
#     options are fixed in every trial (config/tuning/real_arm.yaml)
#   seeds: optimizer seeds; one Optuna study per controller and seed
#   trials: the budget: finished trials (complete or failed) per study
#   batch: trials asked at once per study and run in one batched closed loop; with the
#     CMA-ES sampler, its population size
#   sampler: cmaes (continuous spaces), tpe (multivariate, constant liar) or nsga2;
#     rule consequents (--rules) are categorical, and take tpe
#   max_duration: cap (s) on every scenario's duration, in training and held-out runs
#   training / held_out: scenarios (names in config/scenarios.yaml) and the sample
#     indices of the campaign's arms: first_sample, samples. The two index ranges must
#     not overlap: no held-out arm is ever trained on.
#   cost: per-rollout weights of the campaign metrics (itae, iae, rms_error_deg,
#     max_error_deg, final_error_deg, control_energy, peak_torque, saturation_pct); a
#     trial's cost is the mean over the training scenarios of the mean over the arms
#   bounds: the search space (log-uniform between the two values):
#     lqr: q1..q4 and r of Q = diag(q1..q4), R = r I
#     fuzzy: for each output of Table 3 its geometric middle (within the lqr bound of the
#       same weight) and ratio hi / lo; with --rules the input ranges e_lo, e_hi, de_lo,
#       de_hi (uniform) and the 25 rule consequents
#     pd / computed_torque: kp1, kp2 (N m / rad), kd1, kd2 (N m s / rad) of joint PD or
#       of computed torque's outer loop (1/s^2, 1/s)
description: >-
  The paper-model LQR tuned for ITAE and control energy at once (multi-objective TPE) and
  LQR-FL tuned for ITAE + 0.01 x energy, 100 trials each on three scenarios and 8 sampled
  arms; the LQR front on 32 other arms, on the steps and the moving references, against
  the paper's LQR and LQR-FL, LQR on the supervisor's average weights and tuned LQR-FL.
campaign: robustness/default.yaml
controllers: [lqr_paper, lqrfl_paper]
objectives: [itae, control_energy]
seeds: [0]
trials: 100
batch: 10
sampler: tpe
max_duration: 6.0
training: {scenarios: [table4, quintic, circle], first_sample: 0, samples: 8}
held_out:
  scenarios: [table4, payload, quintic, circle]
  first_sample: 10000
  samples: 32
cost: {itae: 1.0, control_energy: 0.01}
bounds:
  lqr: {q1: [0.01, 1000.0], q2: [0.01, 1000.0], q3: [1.0e-4, 100.0], q4: [1.0e-4, 100.0],
        r: [1.0e-3, 10.0]}
  ratio: [1.01, 100.0]
  inputs: {e_lo: [-3.0, -0.1], e_hi: [0.1, 3.0], de_lo: [-6.0, -0.2], de_hi: [0.2, 6.0]}
  pd: {kp1: [1.0, 10000.0], kp2: [1.0, 10000.0], kd1: [0.1, 1000.0], kd2: [0.1, 1000.0]}
  computed_torque: {kp1: [1.0, 10000.0], kp2: [1.0, 10000.0], kd1: [0.1, 1000.0],
                    kd2: [0.1, 1000.0]}
