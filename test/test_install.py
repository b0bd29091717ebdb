"""
The package installed from a copy of the tree, not the tree itself: every command runs.

``pip install --no-deps --no-build-isolation --prefix`` of a copy installs the package,
its ``config/`` (every folder) and the executables into a scratch prefix, found as a
sourced ROS workspace is (``AMENT_PREFIX_PATH``); the commands run from another directory
with the prefix first on ``sys.path`` and the source tree nowhere on it.
"""

import ast
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import sysconfig
import time

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
# What a build leaves in a tree, and what is not the package's.
NOT_COPIED = ('.git', '.venv', 'out', 'build', 'install', 'log', '*.egg-info', '__pycache__',
              '.pytest_cache')
NODES = ('plant_sim', 'ik_trajectory', 'lqr_controller', 'fuzzy_supervisor', 'arm_visualizer')
# Generous bounds for a loaded machine.
COMMAND_TIMEOUT = 600.0
NODE_UP_SECONDS = 5.0


@pytest.fixture(scope='module')
def installed(tmp_path_factory):
    """Install a copy of the tree into a scratch prefix; return ``(prefix, env, run_dir)``."""
    root = tmp_path_factory.mktemp('install')
    source = root / 'source'
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(*NOT_COPIED))
    prefix = root / 'prefix'
    # --ignore-installed: this environment's own install of the package stays as it is.
    subprocess.run([sys.executable, '-m', 'pip', 'install', '--quiet', '--no-deps',
                    '--ignore-installed', '--no-build-isolation',
                    '--disable-pip-version-check', '--prefix', str(prefix), '.'],
                   cwd=source, check=True, timeout=COMMAND_TIMEOUT)
    shutil.rmtree(source)
    site = Path(sysconfig.get_path('purelib', vars={'base': str(prefix)}))
    env = {**os.environ, 'PYTHONPATH': str(site),
           'AMENT_PREFIX_PATH': os.pathsep.join(
               [str(prefix)] + [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(
                   os.pathsep) if p])}
    run_dir = root / 'run'
    run_dir.mkdir()
    # As after any install: compile the numba kernels once, into the install.
    subprocess.run([sys.executable, '-m', 'lqrfl_ros.core.compiled'], cwd=run_dir, env=env,
                   check=True, timeout=COMMAND_TIMEOUT)
    return prefix, env, run_dir


def lqrfl(installed, *arguments):
    """Run the installed ``lqrfl`` with ``arguments``; return the completed process."""
    prefix, env, run_dir = installed
    return subprocess.run([sys.executable, str(prefix / 'bin' / 'lqrfl')] + list(arguments),
                          cwd=run_dir, env=env, capture_output=True, text=True,
                          timeout=COMMAND_TIMEOUT)


def test_the_installed_package_is_the_one_imported_with_its_config(installed):
    prefix, env, run_dir = installed
    shown = subprocess.run(
        [sys.executable, '-c', 'import sys, lqrfl_ros\n'
         'from lqrfl_ros.core.config_paths import config_dir\n'
         'print(lqrfl_ros.__file__); print(config_dir()); print(sys.path)'],
        cwd=run_dir, env=env, capture_output=True, text=True, check=True, timeout=120)
    module, config, path = shown.stdout.splitlines()
    assert Path(module).is_relative_to(prefix)
    assert Path(config) == prefix / 'share' / 'lqrfl_ros' / 'config'
    # '' is the working directory, the run directory here.
    assert str(REPO) not in ast.literal_eval(path)
    for folder in sorted(p.relative_to(REPO) for p in (REPO / 'config').rglob('*')):
        assert (Path(config).parent / folder).exists(), f'{folder} is not installed'


@pytest.mark.slow
def test_every_lqrfl_command_runs_from_the_install(installed, tmp_path):
    tiny = yaml.safe_load((REPO / 'config/tuning/default.yaml').read_text())
    # A relative campaign name: found in the installed config/.
    tiny.update(campaign='robustness/default.yaml', max_duration=0.3, trials=4, batch=4,
                seeds=[0], controllers=['lqr_paper'],
                training={'scenarios': ['table4'], 'first_sample': 0, 'samples': 1},
                held_out={'scenarios': ['table4'], 'first_sample': 100, 'samples': 1})
    config = tmp_path / 'tiny.yaml'
    config.write_text(yaml.safe_dump(tiny))
    score = tmp_path / 'score.yaml'
    score.write_text(yaml.safe_dump({
        'scenario': 'real_motors', 'controllers': ['pd'],
        'references': {'step': {'trajectory': {'type': 'step', 'q_target_deg': [75.0, 45.0]},
                                'duration': 0.3}},
        'categories': {'time_delay': {'range': [0.0, 20.0], 'levels': 3}}}))
    out = tmp_path / 'out'
    runs = {
        'reproduce': ['reproduce', '--json', str(out / 'reproduce.json')],
        'run': ['run', '--mode', 'lockstep', '--duration', '0.5', '--record',
                str(out / 'run.mcap')],
        'recover': ['recover', str(out / 'run.mcap'), str(out / 'recovered.mcap')],
        'demo': ['demo', '--scenario', 'quintic', '--out', str(out / 'demo')],
        'monitor': ['monitor', '--once'],
        'experiment': ['experiment', '--scenarios', 'table4', '--jobs', '1', '--out',
                       str(out / 'experiment')],
        'robustness': ['robustness', '--samples', '2', '--scenarios', 'table4', '--workers',
                       '1', '--max-duration', '0.3', '--out', str(out / 'robustness'),
                       '--quiet'],
        # The installed default file, on one controller and the registry's arm terms.
        'score': ['score', '--config', str(score), '--workers', '1', '--no-realtime',
                  '--out', str(out / 'score'), '--quiet'],
        'tune': ['tune', '--config', str(config), '--workers', '1', '--out',
                 str(out / 'tune'), '--quiet'],
        'bench': ['bench', '--skip-ros', '--skfuzzy-calls', '1', '--offline-repeats', '1',
                  '--reference-seconds', '0.01', '--batch-sizes', '2', '--batch-seconds',
                  '0.1', '--rss-samples', '10', '--rss-seconds', '0.1', '--tune-seconds',
                  '0.1', '--repeats', '1', '--json', str(out / 'bench.json')],
        'params': ['params'],
    }
    listed = lqrfl(installed, '--help')
    assert listed.returncode == 0, listed.stderr
    commands = listed.stdout.split('COMMAND', 2)[2].split('options:')[0].split()
    assert set(runs) <= set(commands), sorted(set(commands) - set(runs))
    for name, arguments in runs.items():
        result = lqrfl(installed, *arguments)
        assert result.returncode == 0, f'lqrfl {name}: {result.stderr}'
    # The default tuning file is the installed one: read, then the option refused.
    default = lqrfl(installed, 'tune', '--batch', '2', '--out', str(out / 'refused'))
    assert default.returncode == 2 and 'population of at least 4' in default.stderr, \
        default.stderr
    assert (out / 'tune' / 'report.md').is_file() and (out / 'recovered.mcap').is_file()


@pytest.mark.ros
@pytest.mark.parametrize('node', NODES)
def test_every_node_executable_starts_and_stops_from_the_install(installed, node):
    prefix, env, run_dir = installed
    executable = [sys.executable, str(prefix / 'bin' / node)]
    shown = subprocess.run(executable + ['--help'], cwd=run_dir, env=env,
                           capture_output=True, text=True, timeout=COMMAND_TIMEOUT)
    assert shown.returncode == 0 and 'usage' in shown.stdout, shown.stderr
    process = subprocess.Popen(executable, cwd=run_dir, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(NODE_UP_SECONDS)
        assert process.poll() is None, process.stderr.read()
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=COMMAND_TIMEOUT) == 0, process.stderr.read()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        process.stderr.close()
