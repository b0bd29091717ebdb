"""The ``lqrfl`` command line as a whole: one rule for every output path."""

import argparse

from lqrfl_ros.cli.main import build_parser, main
from lqrfl_ros.cli.options import output_dir, output_file
import pytest

# Options and positionals that name something a command writes.
OUTPUTS = {'json', 'plots', 'record', 'out', 'output'}


def subcommands():
    """Return ``{name: parser}`` of every subcommand."""
    action = next(a for a in build_parser()._actions
                  if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize('name', sorted(subcommands()))
def test_every_output_path_follows_the_one_rule(name):
    for action in subcommands()[name]._actions:
        if action.dest in OUTPUTS:
            assert action.type in (output_file, output_dir), (name, action.dest)


def test_missing_output_directories_are_created(tmp_path):
    out = tmp_path / 'a' / 'b' / 'table4.json'
    assert main(['reproduce', '--control-rate', '100', '--supervisor-rate', '10',
                 '--physics-rate', '1000', '--json', str(out)]) == 0
    assert out.is_file()


def test_an_output_directory_that_cannot_be_made_is_one_line(tmp_path, capsys):
    blocker = tmp_path / 'file'
    blocker.write_text('')
    assert main(['reproduce', '--json', str(blocker / 'x.json')]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('lqrfl reproduce: error: cannot create '
                                                   'the directory'), lines
