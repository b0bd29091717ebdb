"""Topic names of the suite (remappable with ``--ros-args -r``)."""

JOINT_STATES = 'joint_states'
DESIRED_JOINT_STATES = 'desired_joint_states'
# The same reference with its acceleration: a one-point trajectory_msgs/JointTrajectory.
DESIRED_TRAJECTORY_POINT = 'desired_trajectory_point'
JOINT_TORQUE_CMD = 'joint_torque_cmd'
LQR_WEIGHTS = 'lqr_weights'
LQR_GAIN = 'lqr_gain'
TARGET_POINT = 'target_point'
# Where the reference in force ends (PointStamped, latched): the visualizer draws it.
TRAJECTORY_GOAL = 'trajectory_goal'
# ik_trajectory's trajectory inputs, in its own namespace as joint_trajectory_controller's.
JOINT_TRAJECTORY = '~/joint_trajectory'
CARTESIAN_PATH = '~/cartesian_path'
ARM_MARKERS = 'arm_markers'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
