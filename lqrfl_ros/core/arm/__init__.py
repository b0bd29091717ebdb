"""The arm: nonlinear dynamics (Eq. 9), kinematics, linear models, the configured arm."""
