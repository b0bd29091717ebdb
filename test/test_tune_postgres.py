"""
``lqrfl tune`` on a real PostgreSQL server: two machines on one study, one of them killed.

The server is pgserver's (PostgreSQL in a wheel, requirements-dev.txt), on a unix socket
in a temporary directory, stopped at the end. The process that is killed runs in a UTS
namespace of its own with another host name, as on another machine: the survivor cannot
see its process, and only the trials' heartbeat tells it that their process is gone.
"""

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.tuning.study import GRACE_PERIOD, open_storage
import optuna
import pytest
import yaml

pgserver = pytest.importorskip('pgserver')

STUDY = 'pg-lqr_paper-seed0'
TRIALS = 40
# Victims started at most, should each tell its running trials before it is killed.
VICTIMS = 3
OTHER_HOST = 'lqrfl-other-host'
# Generous bounds for a loaded machine.
START_TIMEOUT = 300.0
RUN_TIMEOUT = 900.0


def other_host_works():
    """Return whether this user may run a process under another host name (unshare -u)."""
    if shutil.which('unshare') is None:
        return False
    return subprocess.run(['unshare', '--uts', 'hostname', OTHER_HOST],
                          capture_output=True).returncode == 0


@pytest.fixture
def postgresql_url():
    """Yield the URL of a fresh PostgreSQL server on a unix socket; stop it afterwards."""
    # A short directory: the socket path inside it must fit in 107 bytes.
    data = Path(tempfile.mkdtemp(prefix='lqrfl-pg-'))
    server = pgserver.get_server(data, cleanup_mode='delete')
    try:
        yield server.get_uri()
    finally:
        server.cleanup()
        shutil.rmtree(data, ignore_errors=True)


def tune_command(config, out, url):
    return [sys.executable, '-m', 'lqrfl_ros.cli.main', 'tune', '--config', str(config),
            '--out', str(out), '--storage', url, '--study', 'pg', '--workers', '1',
            '--quiet']


def trials_of(url):
    """Return the study's trials (empty before it exists)."""
    try:
        # open_storage: a database being created is waited for, not created a second time.
        return optuna.load_study(study_name=STUDY, storage=open_storage(url)).get_trials(
            deepcopy=False)
    except KeyError:
        return []


def start_victim(config, out, url):
    """Start ``lqrfl tune`` as on another host; return its process."""
    # exec keeps the pid: the one killed is the lqrfl process itself.
    return subprocess.Popen(
        ['unshare', '--uts', 'sh', '-c', f'hostname {OTHER_HOST} && exec "$@"', 'sh']
        + tune_command(config, out, url), stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, start_new_session=True)


def kill_mid_round(victim, url):
    """Kill ``victim`` with SIGKILL once it has told a trial and runs another."""
    deadline = time.monotonic() + START_TIMEOUT
    while True:
        assert victim.poll() is None, 'the victim ended before it could be killed'
        assert time.monotonic() < deadline, f'no trial of the victim in {START_TIMEOUT} s'
        mine = [t for t in trials_of(url)
                if str(t.user_attrs.get('owner')).startswith(f'{OTHER_HOST}:{victim.pid}')]
        if ({'COMPLETE', 'RUNNING'} <= {t.state.name for t in mine}):
            break
        time.sleep(0.05)
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait()


@pytest.mark.slow
@pytest.mark.timeout(START_TIMEOUT + RUN_TIMEOUT + 120)
@pytest.mark.skipif(not other_host_works(), reason='needs unshare -u (root) for a second host')
def test_two_hosts_on_one_study_one_killed_the_other_finishes_the_budget(tmp_path,
                                                                         postgresql_url):
    data = yaml.safe_load(config_path('tuning/default.yaml').read_text())
    data.update(campaign=str(config_path('robustness/default.yaml')), max_duration=1.0,
                trials=TRIALS, batch=4, seeds=[0], controllers=['lqr_paper'],
                training={'scenarios': ['table4'], 'first_sample': 0, 'samples': 2},
                held_out={'scenarios': ['circle'], 'first_sample': 100, 'samples': 2})
    config = tmp_path / 'tune.yaml'
    config.write_text(yaml.safe_dump(data))
    start = time.monotonic()
    survivor = subprocess.Popen(tune_command(config, tmp_path / 'survivor', postgresql_url),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
    victims, kept, left_running = [], {}, []
    try:
        # A victim may tell its last running trials between the look and the kill: then
        # another one is started, on the same other host.
        while not left_running:
            assert len(victims) < VICTIMS, f'{VICTIMS} victims left no trial running'
            victims.append(start_victim(config, tmp_path / f'victim{len(victims)}',
                                        postgresql_url))
            kill_mid_round(victims[-1], postgresql_url)
            trials = trials_of(postgresql_url)
            kept = {t.number: (t.value, t.params) for t in trials if t.state.name == 'COMPLETE'}
            left_running = [t.number for t in trials if t.state.name == 'RUNNING'
                            and str(t.user_attrs.get('owner')).startswith(OTHER_HOST)]
        out, err = survivor.communicate(timeout=RUN_TIMEOUT)
        assert survivor.returncode == 0, err
    finally:
        for process in victims + [survivor]:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    trials = trials_of(postgresql_url)
    after = {t.number: (t.value, t.params) for t in trials if t.state.name == 'COMPLETE'}
    for number, result in kept.items():
        assert after[number] == result
    reasons = {t.number: t.user_attrs.get('fail_reason', '') for t in trials
               if t.state.name == 'FAIL'}
    interrupted = [n for n, reason in reasons.items() if reason.startswith('interrupted')]
    assert left_running and set(left_running) <= set(interrupted)
    for number in left_running:
        assert reasons[number].startswith(f'interrupted: no heartbeat for {GRACE_PERIOD} s')
    assert len(trials) - len(interrupted) == TRIALS
    assert not [t for t in trials if t.state.name in ('RUNNING', 'WAITING')]
    print(f'{len(kept)} complete trials before the kill, all kept; {len(left_running)} '
          f'left running and failed by the heartbeat; {TRIALS} counted; '
          f'{time.monotonic() - start:.0f} s')
