"""
Reading YAML: ``parse_yaml`` against PyYAML's pure-Python safe loader as the reference.

And the bounds on what a user's YAML file may be (doc/failure_behaviour.md): an alias bomb,
a device, a FIFO or a huge file given as ``--params-file`` is one error line, at once.
"""

import os
from pathlib import Path
import resource
import subprocess
import sys
import time
import tracemalloc

from lqrfl_ros.core.config_paths import (config_dir, MAX_YAML_BYTES, MAX_YAML_NODES,
                                         parse_yaml, YamlExpansionError)
from lqrfl_ros.core.sim.scenarios import load_scenarios, ScenarioError
from lqrfl_ros.suite.params_files import ParamsFileError, read_params_file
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


# 342 bytes whose nine levels of nine aliases expand to 9**9 strings.
ALIAS_BOMB = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n' + ''.join(
    f'{b}: &{b} [{",".join([f"*{a}"] * 9)}]\n' for a, b in zip('abcdefgh', 'bcdefghi'))
# Far above the few MB that reading and refusing take: the old reader took gigabytes.
ADDRESS_SPACE_LIMIT = 4 << 30


def test_aliases_within_the_bound_are_expanded_and_a_bomb_is_refused_before_it_is_built():
    assert parse_yaml('a: &x [1, 2]\nb: *x\n') == {'a': [1, 2], 'b': [1, 2]}
    tracemalloc.start()
    try:
        with pytest.raises(YamlExpansionError, match=f'more than {MAX_YAML_NODES} nodes'):
            parse_yaml(ALIAS_BOMB)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5e6, peak
    with pytest.raises(YamlExpansionError, match='contains it'):
        parse_yaml('a: &x [1, *x]')


def test_deep_nesting_is_refused_without_the_slow_parser():
    # The pure-Python parser takes seconds per thousand levels; libyaml stops at 1000.
    with pytest.raises(yaml.YAMLError, match='nesting depth'):
        parse_yaml('[' * 100_000 + ']' * 100_000)


def _special_files(tmp_path):
    fifo = tmp_path / 'fifo.yaml'
    os.mkfifo(fifo)
    big = tmp_path / 'big.yaml'
    with open(big, 'wb') as stream:
        stream.truncate(200 * MAX_YAML_BYTES)  # sparse: 200 MB that take no disk
    bomb = tmp_path / 'bomb.yaml'
    bomb.write_text(ALIAS_BOMB)
    return {'the alias bomb': (bomb, 'aliases'), '/dev/zero': ('/dev/zero', 'character device'),
            'a FIFO': (fifo, 'a FIFO'), 'a 200 MB file': (big, f'larger than {MAX_YAML_BYTES}'),
            'a directory': (tmp_path, 'a directory')}


def test_every_yaml_reader_refuses_what_is_not_a_small_regular_file(tmp_path):
    for what, (path, reason) in _special_files(tmp_path).items():
        for read, error in ((read_params_file, ParamsFileError),
                            (load_scenarios, ScenarioError)):
            with pytest.raises(error, match=reason):
                read(path)


def _limit_address_space():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_LIMIT, ADDRESS_SPACE_LIMIT))


@pytest.mark.slow
def test_lqrfl_run_refuses_such_a_params_file_at_once_with_one_line(tmp_path):
    for what, (path, reason) in _special_files(tmp_path).items():
        start = time.monotonic()
        # The old reader blocked on the FIFO for ever and read /dev/zero until memory ran out.
        result = subprocess.run(
            [sys.executable, '-m', 'lqrfl_ros.cli.main', 'run', '--duration', '1',
             '--params-file', str(path)], capture_output=True, text=True, timeout=120,
            preexec_fn=_limit_address_space)
        elapsed = time.monotonic() - start
        errors = [line for line in result.stderr.splitlines() if line.strip()]
        assert result.returncode == 2 and len(errors) == 1, (what, result.stderr[-2000:])
        assert errors[0].startswith(f'lqrfl run: error: {path}: ') and reason in errors[0], what
        print(f'{what}: refused in {elapsed:.2f} s (process start-up included)')
