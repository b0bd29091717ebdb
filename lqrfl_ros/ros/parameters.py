"""
Parameter declaration with descriptors, and all-or-nothing validation of changes.

Each node declares its parameters here and supplies one ``apply(values)`` function that
builds its configuration from a dict of parameter values and raises ``ValueError`` or
``TypeError`` if it is invalid. The same function validates the start-up values (a params
file) and every run-time change, so a bad value is refused with its reason and nothing
changes.
"""

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.exceptions import ParameterException


class ParameterSpec:
    """One parameter: name, default, description, optional range and read-only flag."""

    def __init__(self, name, default, description, lo=None, hi=None, read_only=False):
        self.name, self.default, self.description = name, default, description
        self.lo, self.hi, self.read_only = lo, hi, read_only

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


class StartupError(ValueError):
    """The node's start-up parameters are invalid; the message says which and why."""


def declare(node, specs, apply):
    """
    Declare ``specs`` on ``node``, apply the start-up values, and guard later changes.

    :param apply: callable taking ``{name: value}`` for every spec; it validates and then
        commits the configuration, raising ValueError/TypeError without side effects.
    :raises StartupError: if the declared (params-file) values are refused.
    """
    try:
        node.declare_parameters('', [(spec.name, spec.default, spec.descriptor())
                                     for spec in specs])
        values = {spec.name: node.get_parameter(spec.name).value for spec in specs}
        apply(values)
    except (ParameterException, TypeError, ValueError) as exc:
        # A params file with a wrong type, an out-of-range or an invalid value lands here.
        # The node is destroyed now: left to the garbage collector, its middleware entities
        # would be torn down at some later moment, after its context is gone, and Fast DDS
        # has been seen to hang there, deleting the participant.
        name = node.get_name()
        node.destroy_node()
        raise StartupError(f'{name}: invalid parameters: {exc}') from exc

    names = {spec.name for spec in specs}

    def on_set(parameters):
        changed = {p.name: p.value for p in parameters if p.name in names}
        if not changed:
            return SetParametersResult(successful=True)
        candidate = {name: node.get_parameter(name).value for name in names}
        candidate.update(changed)
        try:
            apply(candidate)
        except (TypeError, ValueError) as exc:
            node.get_logger().warning(f'refused parameter change {sorted(changed)}: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
