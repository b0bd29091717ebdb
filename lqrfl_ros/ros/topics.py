"""Topic names of the suite (remappable with ``--ros-args -r``)."""

JOINT_STATES = 'joint_states'
DESIRED_JOINT_STATES = 'desired_joint_states'
JOINT_TORQUE_CMD = 'joint_torque_cmd'
LQR_WEIGHTS = 'lqr_weights'
LQR_GAIN = 'lqr_gain'
TARGET_POINT = 'target_point'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
