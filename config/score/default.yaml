# The default `lqrfl score`: every registry controller, and the exact-model LQR and
# LQR-FL with gravity compensation (the paper's designs as a vertical arm needs them), on
# the real-motors arm (gravity,
# friction, rotor inertias behind gears, torque lag, measurement delay, encoder), scored
# in six categories as double_pendulum's robustness leaderboard scores (doc/score.md).
# Keys:
#   scenario: the arm, a scenario of scenarios_file (default config/scenarios.yaml); its
#     arm terms and drive are what every level starts from
#   references: name -> {trajectory (as in scenarios.yaml), duration (s)}; every level
#     runs on each, and a rollout succeeds only if it succeeds on every one
#   controllers: as in an experiment file, registry names or mappings ({controller: pd,
#     kp: [...], kd: [...], label: pd_stiff}); left out: every registry controller
#   seed: the seed of every rollout's noise and pulse (with its category, parameter, level
#     and repetition)
#   rates, tau_max: as in an experiment file
#   success: final_error_deg (both joints, at the end of the run), max_saturation_pct
#     (share of control steps with a torque at the limit), divergence_deg (a rollout whose
#     tracking error ever exceeds it diverged)
#   categories: name -> {range: [lo, hi] in the category's unit, levels (count, evenly
#     spaced), repetitions (of each level, with other seeds; a level passes if more than
#     half succeed)}. Units: velocity_noise rad/s (std of both rate measurements),
#     torque_noise N m (std on both joints), torque_response ms (the drive's time
#     constant), time_delay ms (whole physics steps), perturbation N m (one pulse on each
#     joint, of duration s, starting in start [lo, hi] s, its sign on each joint and its
#     start drawn per repetition). model_inaccuracy takes parameters: name -> [lo, hi], the
#     factor of the arm's value (m1 m2 r1 r2 iz1 iz2 b1 b2 fc1 fc2 ir1 ir2), each alone
#   realtime: controllers (labels of ones without options) run once each through the node
#     suite in realtime on reference (their measured latency, beside the offline delay
#     levels, not scored; lqrfl score --no-realtime skips them)
controllers: [lqr_paper, lqrfl_paper, lqr_exact, lqrfl_exact, lqr_flmean, lqr_flmean_exact,
              lqi_paper, lqi_exact, lqrfl_lqi_paper, lqrfl_lqi_exact, pd, pd_gravity,
              computed_torque,
              {controller: lqr_exact, gravity_compensation: true, label: LQR+g},
              {controller: lqrfl_exact, gravity_compensation: true, label: LQR-FL+g}]
description: >-
  Every registry controller, and the LQR and LQR-FL on Eq. 9 with gravity compensation,
  on the real-motors arm: one arm parameter off at a time,
  velocity and torque noise, a slower torque response, a longer delay and torque pulses,
  on the Table 4 step and a Cartesian circle.
scenario: real_motors
references:
  step: {trajectory: {type: step, q_target_deg: [75.0, 45.0]}, duration: 6.0}
  circle:
    trajectory: {type: circle, center: [0.3, 0.3], radius: 0.1, period: 4.0}
    duration: 4.0
seed: 0
rates: {physics: 1000.0, control: 1000.0, supervisor: 100.0}
tau_max: 10.0
success:
  final_error_deg: 2.0
  max_saturation_pct: 10.0
  divergence_deg: 180.0
categories:
  model_inaccuracy:
    levels: 21
    parameters:
      m1: [0.5, 1.5]
      m2: [0.5, 1.5]
      r1: [0.5, 1.5]
      r2: [0.5, 1.5]
      iz1: [0.5, 1.5]
      iz2: [0.5, 1.5]
      b1: [0.0, 3.0]
      b2: [0.0, 3.0]
      fc1: [0.0, 2.0]
      fc2: [0.0, 2.0]
      ir1: [0.0, 3.0]
      ir2: [0.0, 3.0]
  velocity_noise: {range: [0.0, 0.5], levels: 21, repetitions: 5}
  torque_noise: {range: [0.0, 1.0], levels: 21, repetitions: 5}
  torque_response: {range: [0.0, 40.0], levels: 21}
  time_delay: {range: [0.0, 40.0], levels: 21}
  perturbation:
    range: [0.0, 3.0]
    levels: 21
    repetitions: 5
    duration: 0.1
    start: [1.0, 3.0]
realtime:
  controllers: [lqr_paper, lqrfl_paper, pd]
  reference: step
