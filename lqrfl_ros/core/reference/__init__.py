"""References: joint and Cartesian trajectories the arm is asked to follow."""
