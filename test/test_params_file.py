"""
config/params.yaml holds exactly the nodes' declared defaults, and every node starts with it.

The first tests are plain Python (the SPECS lists against the YAML); the last one starts each
node with ``--params-file`` and reads its parameters back.
"""

import os
from pathlib import Path

from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.suite.parameters import read_params_file
import pytest

PARAMS_FILE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           'config', 'params.yaml')


def load_file():
    """Return the params file as ``{section: {name: value}}`` (sections: '/**', nodes)."""
    return read_params_file(PARAMS_FILE)


def file_values(node_name):
    """Return the values ``node_name`` gets from the file: its section plus ``/**``."""
    sections = load_file()
    declared = {spec.name for spec in NODES[node_name].specs}
    values = {name: value for name, value in sections.get('/**', {}).items()
              if name in declared}
    values.update(sections[node_name])
    return values


def same_type(a, b):
    """Return whether ``a`` and ``b`` have the same ROS parameter type (float vs int, ...)."""
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(type(x) is type(y) for x, y in zip(a, b))
    return type(a) is type(b)


def test_file_has_a_section_per_node_and_a_shared_arm():
    sections = load_file()
    assert set(sections) == {'/**', *NODES}
    assert sorted(sections['/**']) == sorted(f'arm.{name}' for name in
                                             ('m1', 'm2', 'l1', 'l2', 'r1', 'r2', 'iz1', 'iz2'))


def test_shared_section_is_declared_by_a_node():
    declared = {spec.name for entry in NODES.values() for spec in entry.specs}
    assert set(load_file()['/**']) <= declared


@pytest.mark.parametrize('node_name', sorted(NODES))
def test_file_values_are_the_declared_defaults(node_name):
    defaults = {spec.name: spec.default for spec in NODES[node_name].specs}
    values = file_values(node_name)
    missing, extra = sorted(set(defaults) - set(values)), sorted(set(values) - set(defaults))
    assert not missing and not extra, (f'config/params.yaml lacks {node_name} parameters '
                                       f'{missing} and has undeclared ones {extra}')
    for name, default in defaults.items():
        assert values[name] == default, name
        # A 0 where a double is declared would be refused by rclpy at start-up.
        assert same_type(values[name], default), (name, values[name], default)


@pytest.mark.ros
@pytest.mark.parametrize('node_name', sorted(NODES))
def test_node_starts_with_the_params_file(ros, node_name):
    node_class = NODES[node_name].node_class
    node = ros.add(node_class(cli_args=['--ros-args', '--params-file', PARAMS_FILE]))
    values = file_values(node_name)
    assert values
    for name, value in values.items():
        assert node.get_parameter(name).value == value, name


def test_readme_documents_every_parameter():
    readme = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
    for name, entry in NODES.items():
        for spec in entry.specs:
            assert f'`{spec.name}`' in readme, f'README does not document {name}.{spec.name}'
