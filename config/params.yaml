# Default parameters of the suite's nodes, in the standard ROS 2 params-file layout.
# Use with `ros2 run lqrfl_ros <node> --ros-args --params-file config/params.yaml`
# or `lqrfl run --params-file FILE` (a file of your own may hold only what it changes).
# Generated from the nodes' declarations by `lqrfl params --write`; do not edit by hand
# (a test fails when it differs from them). doc/parameters.md has the same, as tables.

/**:
  ros__parameters:
    # The arm, paper Table 2 (declared by plant_sim, ik_trajectory, lqr_controller, arm_visualizer).
    arm:
      # mass of link 1 (kg), paper Table 2; range [0.001, 100]
      m1: 0.53
      # mass of link 2 (kg), paper Table 2; range [0.001, 100]
      m2: 0.33
      # length of link 1 (m), paper Table 2; range [0.001, 10]
      l1: 0.26
      # length of link 2 (m), paper Table 2; range [0.001, 10]
      l2: 0.38
      # joint-to-centre-of-mass distance of link 1 (m), paper Table 2; range [0.0001, 10]
      r1: 0.13
      # joint-to-centre-of-mass distance of link 2 (m), paper Table 2; range [0.0001, 10]
      r2: 0.19
      # inertia about the centre of mass of link 1 (kg m^2), paper Table 2; range [1e-07, 100]
      iz1: 0.013
      # inertia about the centre of mass of link 2 (kg m^2), paper Table 2; range [1e-07, 100]
      iz2: 0.016
      # gravity along -y of the arm's plane (m/s^2; 0: the paper's horizontal arm, 9.81: a
      #   vertical one); range [0, 20]
      gravity: 0.0
      # viscous friction of joint 1 (N m s/rad); range [0, 10]
      b1: 0.0
      # viscous friction of joint 2 (N m s/rad); range [0, 10]
      b2: 0.0
      # Coulomb friction of joint 1 (N m), smooth law fc tanh(dq / fc_speed); range [0, 10]
      fc1: 0.0
      # Coulomb friction of joint 2 (N m), smooth law fc tanh(dq / fc_speed); range [0, 10]
      fc2: 0.0
      # joint rate (rad/s) at which the smooth Coulomb law reaches 76 % of fc; its slope at
      #   rest is fc / fc_speed; range [0.0001, 10]
      fc_speed: 0.01
      # rotor inertia of motor 1 before its gear (kg m^2); range [0, 1]
      ir1: 0.0
      # rotor inertia of motor 2 before its gear (kg m^2); range [0, 1]
      ir2: 0.0
      # gear ratio of motor 1: the armature ir gear^2 on joint 1; range [0.001, 1000]
      gear1: 1.0
      # gear ratio of motor 2: the armature ir gear^2 on joint 2; range [0.001, 1000]
      gear2: 1.0

plant_sim:
  ros__parameters:
    # 'realtime' (wall-clock timer) or 'lockstep' (the plant publishes /clock and steps when
    #   the controller answers); read-only
    mode: realtime
    # RK4 integration rate (Hz); an integer multiple of publish_rate; range [1, 100000];
    #   read-only
    physics_rate: 1000.0
    # physics engine: 'builtin' (RK4 on the model's closed forms) or 'mujoco' (mj_step with
    #   MuJoCo's RK4; doc/arm_model.md); read-only
    engine: builtin
    # engine 'mujoco': an MJCF of the arm (hinge joints joint1, joint2 and a motor on each); ''
    #   builds it from the arm parameters; read-only
    model_file: ''
    # joint state rate (Hz) = control rate; range [1, 10000]; read-only
    publish_rate: 1000.0
    # realtime: offset (s) of the state ticks from whole multiples of the publish period on the
    #   system clock (see doc/timing.md); range [0, 1]; read-only
    tick_phase: 0.0
    # realtime: how many of the latest states the loop timing on /diagnostics covers (served
    #   share, latency percentiles); range [10, 10000000]; read-only
    timing_window: 2000
    # realtime: the loop timing leaves out the states sent in this long (s) after the first
    #   torque command; range [0, 3600]; read-only
    timing_warm_up: 0.0
    # lockstep: /clock rate (Hz of simulated time); a divisor of publish_rate. Joint states
    #   carry every step's stamp; range [0.01, 10000]; read-only
    clock_rate: 100.0
    # lockstep: publish the first state only once this many subscribers of joint_states are
    #   matched; range [0, 1000]; read-only
    lockstep_wait_subscribers: 1
    # initial [q1, q2, dq1, dq2] (rad, rad/s); range each in [-100, 100]; read-only
    initial_state: [0.0, 0.0, 0.0, 0.0]
    # torque limit per joint (N m), always applied; range each in [0.001, 100]
    tau_max: [10.0, 10.0]
    # apply zero torque after this long without a valid command (s, steady clock; realtime
    #   mode); range [0.001, 60]
    command_timeout: 0.1
    # disturbance torque pulse (N m) added to the command; range each in [-100, 100]
    disturbance_torque: [0.0, 0.0]
    # start of the disturbance pulse (s of sim time); range [0, 1e+09]
    disturbance_start: 0.0
    # length of the disturbance pulse (s); 0 = off; range [0, 1e+09]
    disturbance_duration: 0.0
    # std of Gaussian noise on the published [q1, q2, dq1, dq2] (rad, rad/s); range each in [0,
    #   1]
    noise_std: [0.0, 0.0, 0.0, 0.0]
    # seed of the measurement noise and the torque noise; range [0, 2147483647]; read-only
    noise_seed: 0
    # time constant (s) of the first-order torque response after the limit; 0: ideal actuator;
    #   range [0, 10]
    torque_lag: 0.0
    # std of Gaussian noise on each applied torque (N m), drawn every physics step; range [0,
    #   100]
    torque_noise: 0.0
    # measurement delay of angles and rates (physics steps); range [0, 10000]
    delay_steps: 0
    # encoder counts per revolution the angles are quantized to; 0: none; range [0, 2147483647]
    encoder_counts: 0
    # names of the arm's two joints, shoulder first, as in the JointStates and the
    #   trajectories; other joints of a JointState (a gripper) are left out, and torque
    #   commands are in this order (ros2_control's forward_command_controller joints);
    #   read-only
    joint_names: [joint1, joint2]

ik_trajectory:
  ros__parameters:
    # 'realtime' (timer) or 'lockstep' (one reference per joint state, stamped with its
    #   simulated time); read-only
    mode: realtime
    # reference rate in realtime mode (Hz); the controller holds it with its velocity in
    #   between; range [1, 10000]; read-only
    publish_rate: 100.0
    # realtime: offset (s) of the reference ticks from whole multiples of the period on the
    #   system clock (see doc/timing.md); range [0, 1]; read-only
    tick_phase: 0.0004
    # trajectory type, one of ['step', 'quintic', 'joint_waypoints', 'line', 'circle',
    #   'figure_eight', 'cartesian_waypoints']
    trajectory: step
    # time to move to a new target_point (s); range [0.001, 1000]
    retarget_duration: 2.0
    # lower joint limits [q1, q2] (deg) of what target_point, ~/joint_trajectory and
    #   ~/cartesian_path ask for; refused whole beyond them; range each in [-720, 720]
    joint_min_deg: [-180.0, -180.0]
    # upper joint limits [q1, q2] (deg), as joint_min_deg; range each in [-720, 720]
    joint_max_deg: [180.0, 180.0]
    # the fastest a reference may turn a joint (rad/s); faster ones are refused whole; range
    #   [0.001, 1000]
    max_joint_speed: 20.0
    # the torque per joint (N m) a reference may need of the arm model (the plant's torque
    #   limit); references needing more are refused whole; range each in [0.001, 100]
    tau_max: [10.0, 10.0]
    # step: target joint angles (deg); range each in [-720, 720]
    q_target_deg: [75.0, 45.0]
    # step: time of the step (s); range [0, 1e+06]
    t_step: 0.0
    # step / quintic: start joint angles (deg); range each in [-720, 720]
    q_start_deg: [0.0, 0.0]
    # quintic: goal joint angles (deg); range each in [-720, 720]
    q_goal_deg: [75.0, 45.0]
    # quintic / line: motion time (s); range [0.001, 1e+06]
    duration: 2.0
    # quintic: start time (s); range [0, 1e+06]
    t_start: 0.0
    # joint_waypoints: flat [q1, q2, q1, q2, ...] (deg); range each in [-720, 720]
    waypoints_deg: [0.0, 0.0, 75.0, 45.0]
    # waypoints: time of each segment (s)
    segment_durations: [2.0]
    # line: start point [x, y] (m)
    p_start: [0.2, 0.4]
    # line: goal point [x, y] (m)
    p_goal: [0.4, 0.2]
    # circle / figure_eight: centre [x, y] (m)
    center: [0.3, 0.3]
    # circle: radius (m); range [1e-06, 10]
    radius: 0.1
    # circle / figure_eight: period (s); range [0.001, 1e+06]
    period: 4.0
    # circle: start phase (deg); range [-360, 360]
    phase_deg: 0.0
    # figure_eight: full width (m); range [1e-06, 10]
    width: 0.2
    # figure_eight: full height (m); range [1e-06, 10]
    height: 0.1
    # cartesian_waypoints: flat [x, y, ...] (m)
    points: [0.2, 0.4, 0.4, 0.2]
    # IK branch, one of ('up', 'down') (q2 >= 0 is up)
    elbow: up
    # names of the arm's two joints, shoulder first, as in the JointStates and the
    #   trajectories; other joints of a JointState (a gripper) are left out, and torque
    #   commands are in this order (ros2_control's forward_command_controller joints);
    #   read-only
    joint_names: [joint1, joint2]

lqr_controller:
  ros__parameters:
    # 'realtime' or 'lockstep' (answer a state only once the reference with its stamp has
    #   arrived); read-only
    mode: realtime
    # the registry controller this node runs, one of ['lqr_paper', 'lqrfl_paper', 'lqr_exact',
    #   'lqrfl_exact', 'pd', 'computed_torque', 'pd_gravity', 'lqi_paper', 'lqrfl_lqi_paper',
    #   'lqi_exact', 'lqrfl_lqi_exact', 'lqr_flmean', 'lqr_flmean_exact'] (doc/usage.md); '' =
    #   the LQR design of model and supervisor; read-only
    controller: ''
    # controller '': linear model for the LQR design, one of ('paper', 'exact')
    model: paper
    # controller '': take the weights from the fuzzy supervisor on lqr_weights (LQR-FL); false:
    #   q_diag and r only (plain LQR); read-only
    supervisor: true
    # add M(q_ref) ddq_ref + V dq_ref to the feedback
    feedforward: false
    # diagonal of Q = diag(q1..q4), each >= 0; range each in [0, 1e+06]
    q_diag: [1.0, 1.0, 0.0, 0.0]
    # R = r I (> 0); range [1e-09, 1e+06]
    r: 1.0
    # add the design model's gravity torques g(q) at the measured q; the 'exact' model is then
    #   linearized without gravity
    gravity_compensation: false
    # add the design model's friction at the reference rate, f(dq_ref): viscous and smooth
    #   Coulomb
    friction_feedforward: false
    # re-linearization period of the 'exact' model (s); range [0.0001, 1000]
    relinearize_period: 0.01
    # natural frequency of the error response (rad/s), used without kp, kd; range [0.001,
    #   10000]
    wn: 9.42477796076938
    # damping ratio of the error response, used without kp, kd; range [0.001, 100]
    zeta: 1.0
    # integral weights of Q per joint, on w = integral of (q_ref - q) dt (each > 0; the
    #   supervisor leaves them); range each in [1e-09, 1e+06]
    qi: [30.0, 30.0]
    # anti-windup: the command (N m) beyond which a step that would push it further does not
    #   integrate (the plant's tau_max); range [1e-06, 1e+06]
    torque_limit: 10.0
    # zero torque after this long without a valid state (s, steady clock); range [0.001, 60]
    state_timeout: 0.1
    # report the supervisor lost after this long without weights (s, steady clock); the last
    #   valid weights stay in force; range [0.001, 3600]
    weights_timeout: 1.0
    # torque ramp-in time after a stale state (s); range [0, 60]
    resume_ramp: 0.2
    # realtime: rate (Hz) of the gain updates from the latest weights received; newer weights
    #   replace those not yet applied; range [0.1, 10000]; read-only
    weights_rate: 100.0
    # realtime: offset (s) of the gain updates from whole multiples of their period on the
    #   system clock (see doc/timing.md); range [0, 10]; read-only
    weights_phase: 0.0064
    # rate (Hz) of the joint states answered, the sampling rate a new gain must stabilize the
    #   design model at (zero-order hold); range [1, 10000]; read-only
    control_rate: 1000.0
    # configure and activate at start-up (false: start unconfigured and wait for the lifecycle
    #   services); read-only
    autostart: true
    # lockstep only: at multiples of this period (s) wait for the supervisor's weights before
    #   answering; 0 = do not wait; range [0, 1000]; read-only
    lockstep_weights_period: 0.0
    # names of the arm's two joints, shoulder first, as in the JointStates and the
    #   trajectories; other joints of a JointState (a gripper) are left out, and torque
    #   commands are in this order (ros2_control's forward_command_controller joints);
    #   read-only
    joint_names: [joint1, joint2]

fuzzy_supervisor:
  ros__parameters:
    # 'realtime' (timer) or 'lockstep' (evaluate on the states stamped at multiples of the
    #   period); read-only
    mode: realtime
    # evaluation rate (Hz); range [0.01, 10000]; read-only
    rate: 100.0
    # realtime: offset (s) of the evaluations from whole multiples of the period on the system
    #   clock (see doc/timing.md); range [0, 100]; read-only
    tick_phase: 0.0054
    # rule-base YAML file; '' = the package's config/fuzzy.yaml (the paper); a new one is in
    #   force once its tables are built
    rule_base: ''
    # names of the arm's two joints, shoulder first, as in the JointStates and the
    #   trajectories; other joints of a JointState (a gripper) are left out, and torque
    #   commands are in this order (ros2_control's forward_command_controller joints);
    #   read-only
    joint_names: [joint1, joint2]

arm_visualizer:
  ros__parameters:
    # drawings per second (Hz, steady clock in both time modes); range [0.1, 200]; read-only
    rate: 30.0
    # frame of the markers; the arm plane is its x-y plane, the shoulder at its origin
    frame_id: base_link
    # length of the hand's trail (s of joint-state stamps); 0 = no trail; range [0, 600]
    trail_duration: 3.0
    # width of the drawn links (m); joints, trail and targets are drawn in proportion; range
    #   [0.0001, 1]
    link_width: 0.015
    # names of the arm's two joints, shoulder first, as in the JointStates and the
    #   trajectories; other joints of a JointState (a gripper) are left out, and torque
    #   commands are in this order (ros2_control's forward_command_controller joints);
    #   read-only
    joint_names: [joint1, joint2]
