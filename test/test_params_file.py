"""
The generated parameter files: the declared defaults, and every node starts with them.

config/params.yaml holds exactly the nodes' declared defaults and doc/parameters.md is
current. The tests are plain Python (the SPECS lists against the files) but one, which
starts each node with ``--params-file`` and reads its parameters back.
"""

from pathlib import Path

from lqrfl_ros.cli.main import main
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.suite.param_reference import parameters_markdown, stale_files
from lqrfl_ros.suite.params_files import read_params_file
import pytest

REPO = Path(__file__).resolve().parents[1]
PARAMS_FILE = str(REPO / 'config' / 'params.yaml')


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
    assert sorted(sections['/**']) == sorted(
        f'arm.{name}' for name in ('m1', 'm2', 'l1', 'l2', 'r1', 'r2', 'iz1', 'iz2', 'gravity',
                                   'b1', 'b2', 'fc1', 'fc2', 'fc_speed', 'ir1', 'ir2', 'gear1',
                                   'gear2'))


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


def test_generated_files_are_what_the_declarations_give():
    # config/params.yaml and doc/parameters.md are written by `lqrfl params --write`.
    assert stale_files(REPO) == [], 'run lqrfl params --write'


def test_parameter_reference_lists_every_parameter_once_per_node():
    text = parameters_markdown()
    for entry in NODES.values():
        for spec in entry.specs:
            assert f'| `{spec.name}` |' in text, spec.name
    sections = text.split('\n## ')[1:]
    assert [section.split('\n')[0] for section in sections][:len(NODES)] == list(NODES)


def test_lqrfl_params_check_finds_a_stale_file(tmp_path, capsys):
    assert main(['params', '--write', '--root', str(tmp_path)]) == 0
    assert main(['params', '--check', '--root', str(tmp_path)]) == 0
    path = tmp_path / 'config' / 'params.yaml'
    path.write_text(path.read_text().replace('tau_max: [10.0, 10.0]', 'tau_max: [5.0, 5.0]'))
    capsys.readouterr()
    assert main(['params', '--check', '--root', str(tmp_path)]) == 1
    assert 'params.yaml differs from the declarations' in capsys.readouterr().out
