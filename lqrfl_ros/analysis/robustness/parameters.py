"""
The parameters a campaign may make uncertain: their names, units and the values they take.

The order of :data:`PARAMETERS` is the order they are drawn in (each sample's generator of a
parameter is seeded with its position here).
"""

from lqrfl_ros.core.arm.dynamics import ArmParams

ARM_FIELDS = tuple(ArmParams().as_dict())
NOISE_FIELDS = ('noise_q_deg', 'noise_dq_deg')
PULSE_FIELDS = ('disturbance_torque', 'disturbance_start', 'disturbance_duration')
#: Every parameter a campaign may make uncertain, in the order they are drawn.
PARAMETERS = ARM_FIELDS + ('payload',) + NOISE_FIELDS + PULSE_FIELDS
UNITS = {'m1': 'kg', 'm2': 'kg', 'l1': 'm', 'l2': 'm', 'r1': 'm', 'r2': 'm',
         'iz1': 'kg m^2', 'iz2': 'kg m^2', 'payload': 'kg at the tip of link 2',
         'noise_q_deg': 'deg, std of both angle measurements',
         'noise_dq_deg': 'deg/s, std of both rate measurements',
         'disturbance_torque': 'N m, on both joints', 'disturbance_start': 's',
         'disturbance_duration': 's'}
# The values a parameter may take: > 0 for the arm, >= 0 for the rest but the pulse torque.
POSITIVE = set(ARM_FIELDS)
SIGNED = {'disturbance_torque'}
