"""
ROS-free core: dynamics, kinematics, linear models, LQR, fuzzy tuning, metrics, simulation.

Nothing in this package imports rclpy or message types, so it is usable (and tested)
with plain Python.
"""
