"""Fuzzy-tuned LQR (LQR-FL) control of a 2-DOF planar arm on ROS 2."""
