# Scenarios: a reference, a duration and what the plant does to it. Used by
# `lqrfl run --scenario NAME` (through the node suite) and `lqrfl experiment` (offline).
# Trajectory keys are those of lqrfl_ros.core.reference.generators.trajectory_from_config
# (joint angles in degrees, Cartesian in metres). Optional plant keys:
#   initial_state: [q1, q2, dq1, dq2] in rad, rad/s (default: the reference at t = 0, at rest)
#   disturbance: {torque: [N m, N m], start: s, duration: s}
#   noise_std: [q1, q2, dq1, dq2] std of the measurement noise (rad, rad/s)
#   payload_factor: m2 of the real arm = payload_factor * m2 of the model
#   arm: terms of the arm both the model and the plant have (doc/arm_model.md: gravity,
#     b1, b2, fc1, fc2, fc_speed, ir1, ir2, gear1, gear2)
#   drive: the plant's actuator and sensors (torque_lag s, torque_noise N m, delay_steps
#     physics steps, encoder_counts per revolution)
table4:
  description: paper Table 4, step from rest to 75 / 45 deg
  duration: 10.0
  trajectory: {type: step, q_target_deg: [75.0, 45.0]}
quintic:
  description: smooth joint point-to-point, 0 -> 75 / 45 deg in 2 s
  duration: 6.0
  trajectory: {type: quintic, q_start_deg: [0.0, 0.0], q_goal_deg: [75.0, 45.0], duration: 2.0}
circle:
  description: Cartesian circle, r = 0.1 m around (0.3, 0.3) m, period 4 s
  duration: 8.0
  trajectory: {type: circle, center: [0.3, 0.3], radius: 0.1, period: 4.0}
figure_eight:
  description: Cartesian figure-eight 0.2 x 0.1 m around (0.3, 0.3) m, period 6 s
  duration: 12.0
  trajectory: {type: figure_eight, center: [0.3, 0.3], width: 0.2, height: 0.1, period: 6.0}
disturbance:
  description: Table 4 step with a 0.5 N m, 0.2 s torque pulse on both joints at t = 5 s
  duration: 10.0
  trajectory: {type: step, q_target_deg: [75.0, 45.0]}
  disturbance: {torque: [0.5, 0.5], start: 5.0, duration: 0.2}
noise:
  description: Table 4 step with measurement noise (0.2 deg, 1 deg/s std)
  duration: 10.0
  trajectory: {type: step, q_target_deg: [75.0, 45.0]}
  noise_std: [0.0035, 0.0035, 0.0175, 0.0175]
payload:
  description: Table 4 step on an arm whose m2 is 50 % heavier than the model's
  duration: 10.0
  trajectory: {type: step, q_target_deg: [75.0, 45.0]}
  payload_factor: 1.5
boundary:
  description: Cartesian line to a target 5 mm inside the outer workspace boundary
  duration: 6.0
  trajectory: {type: line, p_start: [0.3, 0.3], p_goal: [0.0, 0.635], duration: 3.0}
vertical:
  description: Table 4 step on the arm standing up (gravity along -y)
  duration: 10.0
  trajectory: {type: step, q_target_deg: [75.0, 45.0]}
  arm: {gravity: 9.81}
real_motors:
  description: >-
    Table 4 step on a vertical arm with the friction and geared motors identified on
    double_pendulum's design C.0 (dfki-ric-underactuated-lab: b 0.011 / 0.0044 N m s,
    Coulomb 0.093 / 0.077 N m, rotor 6.3e-5 kg m^2 behind 6:1 gears), a 2 ms torque lag and
    a 2 ms measurement delay (a CAN servo's current loop and bus round trip) and a
    4096-count encoder
  duration: 10.0
  trajectory: {type: step, q_target_deg: [75.0, 45.0]}
  arm: &real_motors_arm {gravity: 9.81, b1: 0.011, b2: 0.0044, fc1: 0.093, fc2: 0.077,
                         fc_speed: 0.01, ir1: 6.3e-5, ir2: 6.3e-5, gear1: 6.0, gear2: 6.0}
  drive: &real_motors_drive {torque_lag: 0.002, delay_steps: 2, encoder_counts: 4096}
real_motors_quintic:
  description: >-
    The quintic point-to-point (0 -> 75 / 45 deg in 2 s) on the real_motors arm and drive
    (the same values, YAML aliases of that scenario's)
  duration: 6.0
  trajectory: {type: quintic, q_start_deg: [0.0, 0.0], q_goal_deg: [75.0, 45.0], duration: 2.0}
  arm: *real_motors_arm
  drive: *real_motors_drive
