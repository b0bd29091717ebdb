# The default `lqrfl robustness` campaign: every LQR and LQR-FL variant and the two
# baselines on 500 arms that differ from the model, under measurement noise and a torque
# pulse. Keys:
#   samples, seed: the sampled arms; sample i of seed s is the same arm in every run
#   chunk_size: rollouts per batch (fixed, so the numbers do not depend on the workers)
#   scenarios: names in scenarios_file (default: config/scenarios.yaml)
#   controllers: as in config/experiments/default.yaml (registry names or mappings)
#   rates, tau_max, arm, max_duration: as in an experiment file
#   overlay_samples: sampled responses drawn over the nominal one in the overlay plots
#   uncertain: parameter -> distribution. Parameters: m1 m2 l1 l2 r1 r2 iz1 iz2 (the
#     ArmParams fields), payload (kg at the tip of link 2), noise_q_deg and noise_dq_deg
#     (std of the angle and rate measurement noise, both joints), disturbance_torque (N m,
#     both joints), disturbance_start and disturbance_duration (s). Distributions:
#       "+/- 10 %"          uniform within 10 % of the nominal value
#       {std: S}            normal around the nominal value ({mean: M, std: S}: around M),
#                           truncated at 5 std
#       {uniform: [lo, hi]} uniform between two values
#       [a, b, c]           one of the values, each equally likely
#       a number            fixed
#     The nominal values are the model arm's, no payload, and the scenario's noise and
#     pulse. A parameter left out keeps its nominal value (the scenario's own noise or
#     pulse, if any).
#   compare: the comparisons by condition (lqrfl robustness --by/--bins/--pair override
#     them): by, sampled parameters (keys of uncertain) whose strata the pairs are
#     compared in (a list distribution by value, any other in quantile bins); bins, the
#     quantile bins (>= 2); pairs, [A, B] controller labels compared arm by arm
#   success: final_error_deg (both joints, at the end of the run), max_saturation_pct
#     (share of control steps with a torque at the limit), divergence_deg (a sample whose
#     tracking error ever exceeds it is unstable), min_success_pct (to pass a scenario,
#     with no unstable sample)
description: >-
  LQR and LQR-FL on the paper and the exact model, with and without feedforward, LQR on
  the time-average weights of LQR-FL (lqr_flmean), and the joint PD and computed torque baselines, on arms whose masses, centres of mass and
  inertias differ from the model, carrying an unknown payload, with noisy measurements
  and a torque pulse.
samples: 500
seed: 0
chunk_size: 500
scenarios: [table4, quintic, circle]
controllers:
  - lqr_paper
  - lqrfl_paper
  - lqr_exact
  - lqrfl_exact
  - {controller: lqr_exact, feedforward: true}
  - {controller: lqrfl_exact, feedforward: true}
  - lqr_flmean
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
  payload: [0.0, 0.1, 0.2, 0.3]
  noise_q_deg: {uniform: [0.0, 0.2]}
  noise_dq_deg: {uniform: [0.0, 1.0]}
  disturbance_torque: {uniform: [-0.5, 0.5]}
  disturbance_start: {uniform: [2.0, 4.0]}
  disturbance_duration: 0.2
success:
  final_error_deg: 1.0
  max_saturation_pct: 10.0
  divergence_deg: 180.0
  min_success_pct: 95.0
compare:
  by: [payload, noise_q_deg, disturbance_torque]
  bins: 4
  pairs: [[lqrfl_paper, lqr_flmean]]
