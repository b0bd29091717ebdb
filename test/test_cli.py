"""The ``lqrfl`` command line as a whole: one rule for every output path."""

import argparse
import subprocess
import sys

from lqrfl_ros.cli.main import build_parser, COMMANDS, main
from lqrfl_ros.cli.options import output_dir, output_directories, output_file
import pytest

# Options and positionals that name something a command writes.
OUTPUTS = {'json', 'plots', 'record', 'out', 'output'}


def subcommands(argv=None):
    """Return ``{name: parser}`` of the subcommands ``build_parser(argv)`` registers."""
    action = next(a for a in build_parser(argv)._actions
                  if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_a_named_command_registers_itself_alone_and_help_lists_every_one():
    assert list(subcommands()) == list(COMMANDS)
    assert list(subcommands(['--help'])) == list(COMMANDS)
    assert list(subcommands(['rnu'])) == list(COMMANDS)  # a typo: argparse lists them all
    for name in COMMANDS:
        assert list(subcommands([name, '--help'])) == [name]


def test_lqrfl_run_imports_neither_plotting_nor_tuning():
    # In a fresh interpreter: this one has imported everything already.
    probe = ('import sys; from lqrfl_ros.cli.main import build_parser; '
             "build_parser(['run']); heavy = ('matplotlib', 'optuna', 'scipy.stats'); "
             'print(sorted(m for m in heavy if m in sys.modules))')
    found = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                           timeout=120)
    assert found.returncode == 0, found.stderr
    assert found.stdout.strip() == '[]'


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


def test_a_rejected_command_line_leaves_no_directory_behind(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    # The default --out (out/experiment) and a nested --json parent: both are made, then
    # the command rejects its arguments.
    assert main(['experiment', '--scenarios', 'moon']) == 2
    assert main(['reproduce', '--control-rate', '7', '--json', 'a/b/table4.json']) == 2
    errors = capsys.readouterr().err.splitlines()
    assert len(errors) == 2 and all(line.startswith('lqrfl ') for line in errors), errors
    assert list(tmp_path.iterdir()) == []


def test_a_failed_command_keeps_what_it_wrote_and_removes_only_empty_directories(tmp_path):
    (tmp_path / 'kept').mkdir()
    args = argparse.Namespace(plots=output_dir(tmp_path / 'kept' / 'plots'),
                              json=output_file(tmp_path / 'new' / 'sub' / 'run.json'),
                              out=output_dir(tmp_path / 'written'))
    with pytest.raises(KeyboardInterrupt):
        with output_directories(args):
            assert (tmp_path / 'kept' / 'plots').is_dir()
            assert (tmp_path / 'new' / 'sub').is_dir()
            (tmp_path / 'written' / 'partial.csv').write_text('1\n')
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ['kept', 'written']
    assert list((tmp_path / 'kept').iterdir()) == []  # existed before: not removed
    assert (tmp_path / 'written' / 'partial.csv').read_text() == '1\n'


def test_a_command_that_succeeds_keeps_only_the_directories_it_wrote_into(tmp_path):
    args = argparse.Namespace(out=output_dir(tmp_path / 'written' / 'dir'),
                              plots=output_dir(tmp_path / 'empty' / 'dir'))
    with output_directories(args):
        (tmp_path / 'written' / 'dir' / 'report.md').write_text('done\n')
    assert (tmp_path / 'written' / 'dir' / 'report.md').is_file()
    assert not (tmp_path / 'empty').exists()


def test_a_replay_writes_nothing_and_leaves_no_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(['robustness', '--samples', '1', '--scenarios', 'table4', '--controllers',
                 'pd', '--max-duration', '0.2', '--replay', '0']) == 0
    assert 'agree' in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []
