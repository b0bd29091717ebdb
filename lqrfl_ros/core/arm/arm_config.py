"""
Arm parameters from a YAML file: the shared ``/**`` section of a ROS params file.

The same file configures the nodes (``config/params.yaml``), so the offline tools and the
node suite read one definition of the arm.
"""

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.config_paths import config_path, read_yaml_file, YamlFileError


class ArmConfigError(ValueError):
    """An arm definition that cannot be read; the message names the file and the problem."""


def load_arm_params(path=None):
    """
    Return the ArmParams of ``path`` (default ``config/params.yaml``).

    The file is a ROS 2 params file whose ``/**: ros__parameters: arm:`` section holds some
    of ``m1 m2 l1 l2 r1 r2 iz1 iz2`` (the rest keep the Table 2 values).
    """
    path = path or config_path('params.yaml')
    try:
        data = read_yaml_file(path) or {}
        arm = data.get('/**', {}).get('ros__parameters', {}).get('arm', {})
        return ArmParams.from_dict(arm)
    except YamlFileError as exc:
        raise ArmConfigError(str(exc)) from exc
    except (AttributeError, TypeError, ValueError) as exc:
        raise ArmConfigError(f'{path}: bad arm section under /** ros__parameters: {exc}') \
            from exc
