"""Reading YAML: ``parse_yaml`` against PyYAML's pure-Python safe loader as the reference."""

from pathlib import Path

from lqrfl_ros.core.config_paths import config_dir, parse_yaml
import pytest
import yaml

YAML_FILES = sorted(Path(config_dir()).rglob('*.yaml'))


def test_every_config_file_parses_as_the_pure_python_loader_parses_it():
    assert len(YAML_FILES) >= 5
    for path in YAML_FILES:
        text = path.read_text()
        assert parse_yaml(text) == yaml.safe_load(text), path


@pytest.mark.parametrize('text', ['a: [1,', 'a: b: c', '\tx: 1', 'a: {b: 1'])
def test_invalid_yaml_raises_with_the_offending_line_shown(text):
    with pytest.raises(yaml.YAMLError) as caught:
        parse_yaml(text)
    message = str(caught.value)
    assert 'line 1' in message
    # The pure-Python parser's message quotes the line and puts a caret under the fault.
    assert text.strip().splitlines()[0] in message and '^' in message


def test_yaml_scalars_resolve_as_yaml_1_1_does():
    assert parse_yaml('a: 1e3\nb: yes\nc: 0x10\nd: ~\ne: .inf') == {
        'a': '1e3', 'b': True, 'c': 16, 'd': None, 'e': float('inf')}
