"""
Parameter declaration with descriptors, and all-or-nothing validation of changes.

Each node declares its parameters here and supplies one ``apply(values)`` function that
builds its configuration from a dict of parameter values and raises ``ValueError`` or
``TypeError`` if it is invalid. The same function validates the start-up values (a params
file) and every run-time change, so a bad value is refused with its reason and nothing
changes.
"""

import math

from lqrfl_ros.ros.log_limit import LogLimiter
from lqrfl_ros.ros.modes import check_sim_time
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.exceptions import ParameterException


class ParameterSpec:
    """One parameter: name, default, description, optional range and read-only flag."""

    def __init__(self, name, default, description, lo=None, hi=None, read_only=False):
        self.name, self.default, self.description = name, default, description
        self.lo, self.hi, self.read_only = lo, hi, read_only

    def check_elements(self, value):
        """
        Raise ValueError unless every element of an array value is finite and in range.

        rclpy enforces the range of a scalar only; an array's range is checked here.
        """
        if not isinstance(self.default, list) or (self.lo is None and self.hi is None):
            return
        lo = -math.inf if self.lo is None else self.lo
        hi = math.inf if self.hi is None else self.hi
        bad = [v for v in value if not (isinstance(v, (int, float)) and math.isfinite(v)
                                        and lo <= v <= hi)]
        if bad:
            raise ValueError(f'{self.name}: every element must be a finite number in '
                             f'[{lo:g}, {hi:g}], got {list(value)}')

    def descriptor(self):
        """Return the ParameterDescriptor with the range filled in where one is given."""
        descriptor = ParameterDescriptor(name=self.name, description=self.description,
                                         read_only=self.read_only)
        if self.lo is not None or self.hi is not None:
            lo = self.lo if self.lo is not None else -1e300
            hi = self.hi if self.hi is not None else 1e300
            if isinstance(self.default, int) and not isinstance(self.default, bool):
                descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi))]
            elif isinstance(self.default, float):
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(lo), to_value=float(hi))]
            else:
                descriptor.additional_constraints = f'each element in [{lo}, {hi}]'
        return descriptor


def apply_checked(specs, apply, values):
    """Check every array's elements against its range, then ``apply(values)``."""
    for spec in specs:
        spec.check_elements(values[spec.name])
    apply(values)


def current_values(node, specs):
    """Return ``{name: value}`` of ``specs`` as ``node`` holds them now."""
    return {spec.name: node.get_parameter(spec.name).value for spec in specs}


def refused_at_start(node, exc):
    """
    Destroy ``node`` and return the StartupError that says why its values were refused.

    The node is destroyed at once: left to the garbage collector, its middleware entities
    would be torn down at some later moment, after its context is gone, and Fast DDS has
    been seen to hang there, deleting the participant.
    """
    name = node.get_name()
    node.destroy_node()
    return StartupError(f'{name}: invalid parameters: {exc}')


class StartupError(ValueError):
    """The node's start-up parameters are invalid; the message says which and why."""


def declare(node, specs, apply, clock_source=False, apply_at_start=True):
    """
    Declare ``specs`` on ``node``, apply the start-up values, and guard later changes.

    Only the declared parameters can change at run time; every other parameter of the
    node, ``use_sim_time`` among them (rclpy declares it), is refused with the reason.
    A node with a ``mode`` parameter must have the ``use_sim_time`` its mode needs
    (:func:`~lqrfl_ros.ros.modes.check_sim_time`; ``clock_source`` for the plant).

    :param apply: callable taking ``{name: value}`` for every spec; it validates and then
        commits the configuration, raising ValueError/TypeError without side effects.
    :param apply_at_start: False for a managed (lifecycle) node, whose ``configure``
        applies the values instead.
    :raises StartupError: if the declared (params-file) values are refused.
    """
    try:
        node.declare_parameters('', [(spec.name, spec.default, spec.descriptor())
                                     for spec in specs])
        values = current_values(node, specs)
        if 'mode' in values:
            check_sim_time(values['mode'], node.get_parameter('use_sim_time').value,
                           clock_source)
        if apply_at_start:
            apply_checked(specs, apply, values)
    except (ParameterException, TypeError, ValueError) as exc:
        # A params file with a wrong type, an out-of-range or an invalid value lands here.
        raise refused_at_start(node, exc) from exc

    names = {spec.name for spec in specs}
    limiter = LogLimiter()

    def warn(text):
        line = limiter.line('parameter', text)
        if line is not None:
            node.get_logger().warning(line)

    def on_set(parameters):
        fixed = sorted(p.name for p in parameters if p.name not in names)
        if fixed:
            reason = (f'{fixed} cannot change at run time: only the parameters this node '
                      'declares for its configuration can (use_sim_time follows the mode)')
            warn(f'refused parameter change: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        changed = {p.name: p.value for p in parameters}
        if not changed:
            return SetParametersResult(successful=True)
        candidate = {name: node.get_parameter(name).value for name in names}
        candidate.update(changed)
        try:
            apply_checked(specs, apply, candidate)
        except (TypeError, ValueError) as exc:
            warn(f'refused parameter change {sorted(changed)}: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
