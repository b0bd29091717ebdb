"""
Optuna studies in a database: one per controller and seed, resumable, shared.

The storage is any Optuna RDB URL (``sqlite:///out/tune/study.db`` by default; a
PostgreSQL URL lets several machines work on one study). A study is named
``[PREFIX-]LABEL[-rules]-seedS`` after its controller's label (a plain registry name is
its own label) and records the setup it was started with (search space, fixed options,
cost, training set, sampler); running the same command again resumes it, and a
command with another setup is refused rather than mixing the two. With objectives
(``Tuning.objectives``) the study of a fixed-weight controller minimizes those two metrics
(the mean over the training scenarios of the mean over the arms) and its Pareto-optimal
trials are the front; the objectives are part of its setup, so a single-objective and a
multi-objective study never mix. Every trial also records its cost (attribute ``cost``).

Trials are asked ``batch`` at a time per study, and the asked trials of every study of a
group run together in one batched closed loop (``evaluation.evaluate``); each is then told
its cost, or failed with its reason in the ``fail_reason`` attribute. A trial counts
toward the budget once it has a result. A trial left running by a process that no longer
exists (killed) is failed as ``interrupted`` and does not count toward the budget: by the
next round of any process on the same host, which finds its process gone, or of any
process anywhere once its Optuna heartbeat (recorded while it runs) is older than
:data:`GRACE_PERIOD`.
"""

from contextlib import contextmanager
import datetime
import fcntl
import json
import os
import socket
import threading
import time
import warnings

from lqrfl_ros.tuning.config import fixed_weight, sampler_name, TuningError
from lqrfl_ros.tuning.evaluation import evaluate
from lqrfl_ros.tuning.space import candidate, controller_of, search_space

INTERRUPTED = 'interrupted'
# A running trial with no owner this long after it started lost its process (s).
ORPHAN_AGE = 60.0
# Optuna's heartbeat of a running trial (s): recorded every HEARTBEAT_INTERVAL by the
# process that runs it; a trial with none for GRACE_PERIOD lost its process, on any host.
HEARTBEAT_INTERVAL = 5
GRACE_PERIOD = 30


def _optuna():
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # TPE's constant liar and the heartbeat are marked experimental; the heartbeat is
    # recorded here around the batched ask and tell, not by Study.optimize.
    warnings.filterwarnings('ignore', category=optuna.exceptions.ExperimentalWarning)
    warnings.filterwarnings('ignore', message='Heartbeat of storage is supposed to be used')
    return optuna


@contextmanager
def _schema_lock(url):
    """
    Hold, for one process at a time, the right to create the tables of a new storage.

    Two processes starting on one new database at once would both find no table and both
    create them: the second fails (``table ... already exists``). For SQLite the lock is
    an ``flock`` of the database's directory (not of the file: closing a descriptor of it
    would drop the POSIX locks SQLite holds on it in this process); a PostgreSQL server
    takes an advisory lock.
    """
    import sqlalchemy
    parsed = sqlalchemy.engine.make_url(url)
    backend = parsed.get_backend_name()
    if backend == 'sqlite' and parsed.database not in (None, '', ':memory:'):
        folder = os.open(os.path.dirname(os.path.abspath(parsed.database)), os.O_RDONLY)
        try:
            fcntl.flock(folder, fcntl.LOCK_EX)
            yield
        finally:
            os.close(folder)
    elif backend == 'postgresql':
        engine = sqlalchemy.create_engine(parsed, poolclass=sqlalchemy.pool.NullPool)
        try:
            with engine.connect() as connection:
                # Any constant key: it only orders the creators; closing the session frees it.
                connection.execute(sqlalchemy.text('SELECT pg_advisory_lock(2606)'))
                yield
        finally:
            engine.dispose()
    else:
        yield


def open_storage(url):
    """Return the Optuna RDB storage at ``url``; raise TuningError if it cannot be used."""
    optuna = _optuna()
    # Several processes write one SQLite file: wait for its lock rather than fail.
    engine = {'connect_args': {'timeout': 60}} if url.startswith('sqlite') else {}
    try:
        with _schema_lock(url):
            return optuna.storages.RDBStorage(url, engine_kwargs=engine,
                                              heartbeat_interval=HEARTBEAT_INTERVAL,
                                              grace_period=GRACE_PERIOD)
    except Exception as exc:  # noqa: B902 - SQLAlchemy and driver errors have no common base
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise TuningError(f'cannot use the storage {url!r}: {first}') from exc


def study_name(prefix, label, seed, rules):
    """Return the study name of the controller labelled ``label`` and optimizer ``seed``."""
    return '-'.join(([prefix] if prefix else []) + [label] + (['rules'] if rules else [])
                    + [f'seed{seed}'])


def study_objectives(tuning, controller):
    """Return the metrics the study of ``controller`` minimizes, or None: its cost."""
    fixed = fixed_weight(controller_of(controller).name)
    return tuning.objectives if tuning.objectives and fixed else None


def fingerprint(tuning, controller, rules):
    """
    Return the setup a study of ``controller`` is bound to, as a JSON-able mapping.

    Fixed options are part of it when there are any (a plain name's setup has none).
    """
    spec = controller_of(controller)
    objectives = study_objectives(tuning, spec)
    setup = {} if objectives is None else {'objectives': list(objectives)}
    if spec.options:
        setup['options'] = json.loads(json.dumps(spec.options))
    return {**setup, 'space': [d.name for d in search_space(tuning.bounds, spec.name, rules)],
            'bounds': json.loads(json.dumps(tuning.bounds)), 'cost': tuning.cost,
            'sampler': sampler_name(tuning, rules),
            'training': {'scenarios': [s.name for s in tuning.training.scenarios],
                         'samples': list(tuning.training.indices),
                         'durations': [s.duration for s in tuning.training.scenarios]},
            'campaign': tuning.campaign.source}


def _sampler(tuning, seed, rules):
    optuna = _optuna()
    if sampler_name(tuning, rules) == 'cmaes':
        return optuna.samplers.CmaEsSampler(seed=seed, popsize=tuning.batch,
                                            warn_independent_sampling=False)
    if sampler_name(tuning, rules) == 'nsga2':
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=tuning.batch)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                      n_startup_trials=max(10, tuning.batch))


def open_study(storage, tuning, controller, seed, rules, prefix=None):
    """
    Create or load the study of ``controller`` and ``seed``; refuse one of another setup.

    ``controller``: a registry name or ControllerSpec (``space.controller_of``).
    """
    optuna = _optuna()
    spec = controller_of(controller)
    label = study_name(prefix, spec.label, seed, rules)
    objectives = study_objectives(tuning, spec)
    study = optuna.create_study(storage=storage, study_name=label,
                                directions=['minimize'] * len(objectives or ('cost',)),
                                sampler=_sampler(tuning, seed, rules), load_if_exists=True)
    setup = fingerprint(tuning, spec, rules)
    stored = study.user_attrs.get('setup')
    if stored is None:
        study.set_user_attr('setup', setup)
        study.set_user_attr('controller', spec.name)
        study.set_user_attr('seed', seed)
    elif stored != setup:
        changed = sorted(key for key in set(setup) | set(stored)
                         if stored.get(key) != setup.get(key))
        raise TuningError(f'study {label!r} in this storage was run with another setup '
                          f'({", ".join(changed)} differ); give another --study or '
                          '--storage to start a new one')
    return study


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _owner():
    return f'{socket.gethostname()}:{os.getpid()}'


def _dead_pid(owner, host):
    """Return the pid of ``owner`` (``host:pid``) if it is a gone process of ``host``."""
    owner_host, _, pid = (owner or '').rpartition(':')
    return pid if owner_host == host and not _alive(int(pid)) else None


def fail_interrupted(storage, study, orphan_age=ORPHAN_AGE):
    """
    Fail the trials whose process is gone; return how many.

    Those are the running trials owned by a process of this host that no longer exists,
    the trials such a process enqueued but never asked (popped here, then failed), the
    running trials of any host whose heartbeat is older than the storage's grace period,
    and the running trials that have had no owner for ``orphan_age`` seconds (asked by a
    process that ended before its first heartbeat and recording itself, which a live
    process does at once).
    """
    optuna = _optuna()
    state = optuna.trial.TrialState
    host, count = socket.gethostname(), 0
    # Optuna's own query (fail_stale_trials uses it), so the reason can be recorded first.
    stale = set(storage._get_stale_trial_ids(study._study_id))
    now = datetime.datetime.now()
    waiting = sum(1 for trial in study.get_trials(deepcopy=False, states=(state.WAITING,))
                  if _dead_pid(trial.user_attrs.get('enqueued_by'), host))
    for _ in range(waiting):
        # ask() pops the oldest waiting trial: the dead process's.
        popped = study.ask()
        popped.set_user_attr('fail_reason', f'{INTERRUPTED}: enqueued by a process that '
                                            'ended before asking it')
        study.tell(popped, state=state.FAIL)
        count += 1
    for trial in study.get_trials(deepcopy=False, states=(state.RUNNING,)):
        owner = trial.user_attrs.get('owner')
        pid = _dead_pid(owner, host)
        if pid is not None:
            reason = f'{INTERRUPTED}: process {pid} ended before the trial did'
        elif trial._trial_id in stale:
            reason = (f'{INTERRUPTED}: no heartbeat for {GRACE_PERIOD} s from its process '
                      f'{owner}')
        elif owner is None and (now - trial.datetime_start).total_seconds() >= orphan_age:
            reason = f'{INTERRUPTED}: its process ended before recording itself'
        else:
            continue
        try:
            # A trial of another process has no Trial object here: set through the storage.
            storage.set_trial_user_attr(trial._trial_id, 'fail_reason', reason)
            study.tell(trial.number, state=state.FAIL)
        except (optuna.exceptions.UpdateFinishedTrialError, ValueError):
            continue  # another process failed it first ("Cannot tell a FAIL trial")
        count += 1
    return count


def counted(trial):
    """Return whether a finished trial counts toward the budget (not an interrupted one)."""
    state = trial.state.name
    return state == 'COMPLETE' or (state == 'FAIL' and not str(
        trial.user_attrs.get('fail_reason', '')).startswith(INTERRUPTED))


def budget_used(study):
    """Return the number of trials with a result: complete, or failed for a reason."""
    return sum(counted(trial) for trial in study.get_trials(deepcopy=False))


def _running_elsewhere(study):
    optuna = _optuna()
    mine = _owner()
    return sum(1 for trial in study.get_trials(deepcopy=False,
                                               states=(optuna.trial.TrialState.RUNNING,))
               if trial.user_attrs.get('owner') != mine)


@contextmanager
def _heartbeat(storage, trials):
    """Record the heartbeat of ``trials`` every ``HEARTBEAT_INTERVAL`` while the block runs."""
    stop = threading.Event()

    def beat():
        while True:
            for trial in trials:
                storage.record_heartbeat(trial._trial_id)
            if stop.wait(storage.get_heartbeat_interval()):
                return
    thread = threading.Thread(target=beat, name='heartbeat', daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def suggest(trial, space):
    """Return a point of ``space`` asked from an Optuna ``trial``."""
    values = {}
    for dim in space:
        if dim.choices is not None:
            values[dim.name] = trial.suggest_categorical(dim.name, list(dim.choices))
        else:
            values[dim.name] = trial.suggest_float(dim.name, dim.low, dim.high, log=dim.log)
    return values


def tune_studies(tuning, controller, seeds, storage_url, rules=False, prefix=None,
                 on_round=None):
    """
    Run the studies of ``controller`` (name or ControllerSpec) for ``seeds`` to their budget.

    Each round first fails the trials whose process is gone (:func:`fail_interrupted`),
    then asks up to ``tuning.batch`` trials of every unfinished study and evaluates them
    all in one batched run of the training set, recording their heartbeat meanwhile;
    ``on_round`` is then called with the trials told so far. With nothing left to ask
    while other processes still run trials of a study, it waits for them: should one of
    them die, its trials are failed here and, while the budget is not met, asked again.
    Returns the trials told this call.
    """
    optuna = _optuna()
    spec = controller_of(controller)
    storage = open_storage(storage_url)
    studies = [open_study(storage, tuning, spec, seed, rules, prefix) for seed in seeds]
    space = search_space(tuning.bounds, spec.name, rules)
    objectives = study_objectives(tuning, spec)
    told = 0
    while True:
        asked, waiting = [], False
        for study in studies:
            fail_interrupted(storage, study)
            used, elsewhere = budget_used(study), _running_elsewhere(study)
            # Running trials of other processes are waited for, budget met or not: a dead
            # one's are failed here (its heartbeat stops), and the study ends with none
            # running.
            waiting |= elsewhere > 0
            for _ in range(max(0, min(tuning.batch, tuning.trials - used - elsewhere))):
                # Enqueued with its process, so that one that ends before asking it is
                # known; ask() may pop a trial another process enqueued. The owner is set
                # after the first heartbeat: a running trial with an owner has a
                # heartbeat, and one without is an orphan after ORPHAN_AGE.
                study.enqueue_trial({}, user_attrs={'enqueued_by': _owner()})
                trial = study.ask()
                storage.record_heartbeat(trial._trial_id)
                trial.set_user_attr('owner', _owner())
                try:
                    asked.append((study, trial, candidate(spec, suggest(trial, space))))
                except ValueError as exc:
                    trial.set_user_attr('fail_reason', f'{type(exc).__name__}: {exc}')
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
        if not asked:
            if not waiting:
                for study in studies:
                    _fail_own_waiting(study)
                return told
            time.sleep(HEARTBEAT_INTERVAL)
            continue
        with _heartbeat(storage, [trial for _, trial, _ in asked]):
            results = evaluate(tuning.campaign, [item for _, _, item in asked],
                               tuning.training, tuning.cost, objectives or ())
        for (study, trial, _), result in zip(asked, results):
            if result.error:
                trial.set_user_attr('fail_reason', result.error)
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
            else:
                trial.set_user_attr('scenario_costs', result.costs.mean(axis=1).tolist())
                trial.set_user_attr('cost', result.cost)
                study.tell(trial, result.means(objectives) if objectives else result.cost)
            told += 1
        if on_round is not None:
            on_round(told)


def _fail_own_waiting(study):
    """
    Fail, as interrupted, the waiting trials this process enqueued and will not ask.

    ``ask`` pops the oldest waiting trial, so a process that asked another's (one a
    process killed between its enqueue and its ask left behind) leaves one of its own
    waiting; its last round over, nobody asks that one, and it would stand in the study as
    a trial without a result.
    """
    optuna = _optuna()
    state = optuna.trial.TrialState
    mine = _owner()
    own = sum(1 for trial in study.get_trials(deepcopy=False, states=(state.WAITING,))
              if trial.user_attrs.get('enqueued_by') == mine)
    for _ in range(own):
        popped = study.ask()
        popped.set_user_attr('fail_reason', f'{INTERRUPTED}: enqueued, not asked: its '
                                            'process had asked an older waiting trial')
        study.tell(popped, state=state.FAIL)


def trial_cost(trial):
    """Return a complete trial's cost: its value, or a multi-objective trial's ``cost``."""
    return trial.value if len(trial.values) == 1 else trial.user_attrs['cost']


def best_trial(study):
    """Return the study's complete trial of the lowest cost, or None if none completed."""
    optuna = _optuna()
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    return min(complete, key=trial_cost) if complete else None
