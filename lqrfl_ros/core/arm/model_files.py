"""
The arm as model files other tools load: MJCF (MuJoCo) and URDF (Pinocchio, RViz, ...).

Both describe the same two links as :class:`~lqrfl_ros.core.arm.dynamics.ArmParams`: link 1
from the base along x, joint ``joint1`` at the origin and ``joint2`` at ``(l1, 0, 0)``,
both about z, each link's centre of mass at ``r`` along it with inertia ``iz`` about z.
Gravity is along -y of the plane. The MJCF carries the joints' viscous damping and
armature and two torque motors ``motor1, motor2`` (gear 1: the command is the joint
torque); the URDF the damping in ``<dynamics>`` (armature and gravity are not URDF
fields: a loader sets them, as :mod:`test_pinocchio` does). Coulomb friction is in
neither: the project applies its smooth law itself (``dynamics.py``).
"""

from lqrfl_ros.core.arm.dynamics import ArmParams

#: The joint and motor names every model file uses.
JOINTS = ('joint1', 'joint2')
MOTORS = ('motor1', 'motor2')
# Drawing radius of the links (m): geometry only, no mass.
LINK_RADIUS = 0.01


class ModelFileError(ValueError):
    """A model file that cannot be written or used; the message says what to fix."""


def _check(params):
    if not isinstance(params, ArmParams):
        raise TypeError(f'a model file needs ArmParams, got {type(params).__name__}')
    return params


def _g(value):
    """Return ``value`` with every digit a float has, so the file holds the same number."""
    return repr(float(value))


def mjcf(params=None, timestep=0.001, name='lqrfl_arm'):
    """Return the MJCF text of the arm, stepped by MuJoCo's RK4 at ``timestep`` (s)."""
    params = _check(params if params is not None else ArmParams())
    if not timestep > 0.0:
        raise ModelFileError(f'timestep must be > 0 s, got {timestep}')
    armature = params.armature()
    links = []
    for i, (length, r, mass, iz) in enumerate(((params.l1, params.r1, params.m1, params.iz1),
                                               (params.l2, params.r2, params.m2, params.iz2))):
        damping = (params.b1, params.b2)[i]
        pos = '0 0 0' if i == 0 else f'{_g(params.l1)} 0 0'
        links.append(
            f'<body name="link{i + 1}" pos="{pos}">\n'
            f'  <joint name="{JOINTS[i]}" type="hinge" axis="0 0 1" '
            f'damping="{_g(damping)}" armature="{_g(armature[i])}"/>\n'
            f'  <inertial pos="{_g(r)} 0 0" mass="{_g(mass)}" '
            f'diaginertia="{_g(iz)} {_g(iz)} {_g(iz)}"/>\n'
            f'  <geom type="capsule" fromto="0 0 0 {_g(length)} 0 0" size="{LINK_RADIUS}" '
            'contype="0" conaffinity="0" mass="0"/>\n')
    body = links[0] + '  ' + links[1].replace('\n', '\n  ').rstrip() + '\n  </body>\n</body>'
    body = '\n'.join('    ' + line for line in body.splitlines())
    motors = '\n'.join(f'    <motor name="{motor}" joint="{joint}" gear="1"/>'
                       for motor, joint in zip(MOTORS, JOINTS))
    return (f'<mujoco model="{name}">\n'
            '  <compiler angle="radian" inertiafromgeom="false"/>\n'
            f'  <option timestep="{_g(timestep)}" integrator="RK4" '
            f'gravity="0 {_g(-params.gravity)} 0">\n'
            '    <flag contact="disable"/>\n'
            '  </option>\n'
            '  <worldbody>\n'
            f'{body}\n'
            '  </worldbody>\n'
            '  <actuator>\n'
            f'{motors}\n'
            '  </actuator>\n'
            '</mujoco>\n')


def urdf(params=None, name='lqrfl_arm'):
    """Return the URDF text of the arm (continuous joints: the arm has no joint limits)."""
    params = _check(params if params is not None else ArmParams())
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="base_link"/>']
    parent = 'base_link'
    for i, (length, r, mass, iz) in enumerate(((params.l1, params.r1, params.m1, params.iz1),
                                               (params.l2, params.r2, params.m2, params.iz2))):
        origin = '0 0 0' if i == 0 else f'{_g(params.l1)} 0 0'
        link = f'link{i + 1}'
        parts.append(
            f'  <joint name="{JOINTS[i]}" type="continuous">\n'
            f'    <parent link="{parent}"/>\n    <child link="{link}"/>\n'
            f'    <origin xyz="{origin}" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n'
            f'    <dynamics damping="{_g((params.b1, params.b2)[i])}" friction="0"/>\n'
            '  </joint>\n'
            f'  <link name="{link}">\n'
            '    <inertial>\n'
            f'      <origin xyz="{_g(r)} 0 0" rpy="0 0 0"/>\n'
            f'      <mass value="{_g(mass)}"/>\n'
            f'      <inertia ixx="{_g(iz)}" ixy="0" ixz="0" iyy="{_g(iz)}" iyz="0" '
            f'izz="{_g(iz)}"/>\n'
            '    </inertial>\n'
            '    <visual>\n'
            f'      <origin xyz="{_g(length / 2.0)} 0 0" rpy="0 1.5707963267948966 0"/>\n'
            f'      <geometry><cylinder radius="{LINK_RADIUS}" length="{_g(length)}"/>'
            '</geometry>\n'
            '    </visual>\n'
            '  </link>')
        parent = link
    parts.append('</robot>\n')
    return '\n'.join(parts)
