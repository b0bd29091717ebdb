"""
The parameter files generated from the nodes' declarations.

They are ``config/params.yaml`` (the defaults) and ``doc/parameters.md`` (the reference).
The nodes' ``SPECS`` (through ``nodes/registry.py``) are the one source of every
parameter's name, default, range, description and read-only flag; both files are written
from them by ``lqrfl params --write``, and a test fails when either differs from what the
specs give, as ros2_controllers' generate_parameter_library does for its nodes.
"""

from pathlib import Path
import textwrap

from lqrfl_ros.core.generated_files import write_generated_file
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros.arm_parameters import arm_parameter_specs
from lqrfl_ros.suite.params_files import WILDCARD
import yaml

COMMENT_WIDTH = 95
# The parameters every node that declares them shares, written once under /**.
SHARED = tuple(spec.name for spec in arm_parameter_specs())
YAML_HEADER = """\
# Default parameters of the suite's nodes, in the standard ROS 2 params-file layout.
# Use with `ros2 run lqrfl_ros <node> --ros-args --params-file config/params.yaml`
# or `lqrfl run --params-file FILE` (a file of your own may hold only what it changes).
# Generated from the nodes' declarations by `lqrfl params --write`; do not edit by hand
# (a test fails when it differs from them). doc/parameters.md has the same, as tables.
"""


def _value(value):
    """Return ``value`` as one line of YAML (flow style)."""
    return yaml.safe_dump(value, default_flow_style=True, width=1000).strip().removesuffix(
        '\n...').removesuffix('...').strip()


def _number(value):
    return str(value) if isinstance(value, int) else f'{value:g}'


def _range(spec):
    """Return the range text of ``spec``: ``[lo, hi]``, one end, or ''."""
    if spec.lo is None and spec.hi is None:
        return ''
    lo = '-inf' if spec.lo is None else _number(spec.lo)
    hi = 'inf' if spec.hi is None else _number(spec.hi)
    each = 'each in ' if isinstance(spec.default, list) else ''
    return f'{each}[{lo}, {hi}]'


def _comment(spec):
    parts = [spec.description]
    if _range(spec):
        parts.append(f'range {_range(spec)}')
    if spec.read_only:
        parts.append('read-only')
    return '; '.join(parts)


def _users(name):
    return [node for node, entry in NODES.items()
            if any(spec.name == name for spec in entry.specs)]


def _shared_specs():
    """Return the shared specs (each declared alike by every node that has it)."""
    first = {}
    for entry in NODES.values():
        for spec in entry.specs:
            if spec.name in SHARED:
                first.setdefault(spec.name, spec)
    return [first[name] for name in SHARED if name in first]


def _yaml_section(lines, specs, indent):
    """Append ``specs`` to ``lines``, dotted names nested, each with its comment."""
    open_groups = []
    for spec in specs:
        *groups, leaf = spec.name.split('.')
        if groups != open_groups:
            for depth, group in enumerate(groups):
                lines.append(' ' * (indent + 2 * depth) + f'{group}:')
            open_groups = groups
        pad = ' ' * (indent + 2 * len(groups))
        lines += textwrap.wrap(_comment(spec), COMMENT_WIDTH, initial_indent=f'{pad}# ',
                               subsequent_indent=f'{pad}#   ', break_on_hyphens=False)
        lines.append(f'{pad}{leaf}: {_value(spec.default)}')


def params_yaml():
    """Return the text of ``config/params.yaml``."""
    lines = [YAML_HEADER.rstrip('\n'), '']
    lines += [f'{WILDCARD}:', '  ros__parameters:',
              f'    # The arm, paper Table 2 (declared by {", ".join(_users(SHARED[0]))}).']
    _yaml_section(lines, _shared_specs(), 4)
    for name, entry in NODES.items():
        lines += ['', f'{name}:', '  ros__parameters:']
        _yaml_section(lines, [spec for spec in entry.specs if spec.name not in SHARED], 4)
    return '\n'.join(lines) + '\n'


def _cell(text):
    return str(text).replace('|', '\\|')


def _markdown_table(specs):
    lines = ['| parameter | type | default | range | read-only | description |',
             '|---|---|---|---|---|---|']
    for spec in specs:
        kind = type(spec.default).__name__
        if isinstance(spec.default, list):
            kind = f'{type(spec.default[0]).__name__}[{len(spec.default)}]' if spec.default \
                else 'list'
        lines.append(f'| `{spec.name}` | {kind} | `{_cell(_value(spec.default))}` | '
                     f'{_cell(_range(spec))} | {"yes" if spec.read_only else ""} | '
                     f'{_cell(spec.description)} |')
    return lines


def parameters_markdown():
    """Return the text of ``doc/parameters.md``."""
    lines = ['# Parameters', '',
             "Generated from the nodes' declarations by `lqrfl params --write`; do not edit",
             'by hand (a test fails when it differs from them). The defaults are',
             '`config/params.yaml`, generated from the same declarations.', '',
             'Every parameter is declared with a descriptor (description, range, read-only).',
             'A change (`ros2 param set`, or a params file at start-up) is validated',
             "all-or-nothing by the function that builds the node's configuration: a bad value",
             'is refused with the reason and nothing changes. rclpy checks the ranges of',
             'scalars; the nodes check arrays themselves. Read-only parameters can only be',
             'set at start-up.', '']
    for name, entry in NODES.items():
        own = [spec for spec in entry.specs if spec.name not in SHARED]
        lines += [f'## {name}', ''] + _markdown_table(own) + ['']
    lines += [f'## Shared: the arm (`{WILDCARD}` in a params file)', '',
              f'Declared by {", ".join(f"`{n}`" for n in _users(SHARED[0]))}.', '']
    lines += _markdown_table(_shared_specs()) + ['']
    return '\n'.join(lines)


GENERATED = {'config/params.yaml': params_yaml, 'doc/parameters.md': parameters_markdown}


def stale_files(root):
    """Return the generated files under ``root`` (the source tree) that differ from the specs."""
    root = Path(root)
    return [name for name, make in GENERATED.items()
            if not (root / name).is_file() or (root / name).read_text() != make()]


def write_generated(root):
    """Write every generated file under ``root``; return the paths written."""
    root = Path(root)
    return [write_generated_file(root / name, make()) for name, make in GENERATED.items()]
