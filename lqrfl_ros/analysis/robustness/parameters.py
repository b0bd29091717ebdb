"""
The parameters a campaign may make uncertain: their names, units and the values they take.

The order of :data:`PARAMETERS` is the order they are drawn in (each sample's generator of a
parameter is seeded with its position here).
"""

from lqrfl_ros.core.arm.drive import DriveParams
from lqrfl_ros.core.arm.dynamics import ArmParams, BUILT_FIELDS, LINK_FIELDS, SCALE_FIELDS

ARM_FIELDS = tuple(ArmParams().as_dict())
NOISE_FIELDS = ('noise_q_deg', 'noise_dq_deg')
PULSE_FIELDS = ('disturbance_torque', 'disturbance_start', 'disturbance_duration')
#: The drive's parameters (core/arm/drive.py); the integer ones are drawn and rounded.
DRIVE_FIELDS = tuple(DriveParams().__dataclass_fields__)
INTEGER_FIELDS = {'delay_steps', 'encoder_counts'}
#: Every parameter a campaign may make uncertain, in the order they are drawn. The terms of
#: the arm as it is built and the drive come last, so that a sample of the links, payload,
#: noise and pulse is the one it was before they existed.
PARAMETERS = (LINK_FIELDS + ('payload',) + NOISE_FIELDS + PULSE_FIELDS + BUILT_FIELDS
              + SCALE_FIELDS + DRIVE_FIELDS)
UNITS = {'m1': 'kg', 'm2': 'kg', 'l1': 'm', 'l2': 'm', 'r1': 'm', 'r2': 'm',
         'iz1': 'kg m^2', 'iz2': 'kg m^2', 'payload': 'kg at the tip of link 2',
         'noise_q_deg': 'deg, std of both angle measurements',
         'noise_dq_deg': 'deg/s, std of both rate measurements',
         'disturbance_torque': 'N m, on both joints', 'disturbance_start': 's',
         'disturbance_duration': 's', 'gravity': 'm/s^2 along -y', 'b1': 'N m s/rad',
         'b2': 'N m s/rad', 'fc1': 'N m', 'fc2': 'N m', 'fc_speed': 'rad/s',
         'ir1': 'kg m^2', 'ir2': 'kg m^2', 'gear1': '', 'gear2': '', 'torque_lag': 's',
         'torque_noise': 'N m, std on both joints', 'delay_steps': 'physics steps',
         'encoder_counts': 'per revolution'}
# The values a parameter may take: > 0 for the links, the gears and the Coulomb speed,
# >= 0 for the rest but the pulse torque.
POSITIVE = set(LINK_FIELDS) | set(SCALE_FIELDS)
SIGNED = {'disturbance_torque'}
