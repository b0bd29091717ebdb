"""
Run every study of a tuning setup on a pool of processes, with progress from the storage.

The studies are split into groups (one controller, some seeds), one group per worker
process; a group's trials run together in one batched loop. Progress is read from the
storage itself, so it counts the trials of every process and machine on the study.
"""

from concurrent.futures import FIRST_COMPLETED, wait

from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.tuning.space import family
from lqrfl_ros.tuning.study import budget_used, open_storage, open_study, tune_studies


def groups(tuning, workers):
    """
    Return ``[(ControllerSpec, seeds)]``: every study once, the slowest groups first.

    With several workers the studies are split into up to two groups per worker, so that
    a worker done with a quick controller (LQR) takes a share of a slow one (LQR-FL, whose
    supervisor and gain redesigns roughly double the cost of a rollout).
    """
    result = [(spec, list(tuning.seeds)) for spec in tuning.controllers]
    target = 1 if workers == 1 else 2 * workers
    while len(result) < target and any(len(seeds) > 1 for _, seeds in result):
        k = max(range(len(result)), key=lambda i: len(result[i][1]))
        spec, seeds = result.pop(k)
        half = len(seeds) // 2
        result[k:k] = [(spec, seeds[:half]), (spec, seeds[half:])]
    result.sort(key=lambda group: (family(group[0].name) != 'fuzzy', -len(group[1])))
    return [(spec, tuple(seeds)) for spec, seeds in result]


def _studies(tuning, storage_url, rules, prefix):
    """Open every study of ``tuning`` (refusing a changed setup); return them in a list."""
    storage = open_storage(storage_url)
    return [open_study(storage, tuning, spec, seed, rules, prefix)
            for spec in tuning.controllers for seed in tuning.seeds]


def run_tuning(tuning, storage_url, rules=False, prefix=None, workers=1, progress=None,
               poll=1.0):
    """
    Bring every study of ``tuning`` to its budget; return the trials told by this call.

    :param progress: called with the number of trials with a result over all studies.
    """
    # Opening every study first refuses a changed setup before any work starts.
    studies = _studies(tuning, storage_url, rules, prefix)
    start = sum(budget_used(study) for study in studies)
    if progress is not None:
        progress(start)
    plan = groups(tuning, workers)
    if workers == 1 or len(plan) == 1:
        told = 0
        for spec, seeds in plan:
            base = start + told
            told += tune_studies(tuning, spec, seeds, storage_url, rules, prefix,
                                 on_round=None if progress is None else (
                                     lambda count, base=base: progress(base + count)))
        return told
    told = 0
    with process_pool(min(workers, len(plan))) as pool:
        pending = {pool.submit(tune_studies, tuning, spec, seeds, storage_url, rules, prefix)
                   for spec, seeds in plan}
        while pending:
            done, pending = wait(pending, timeout=poll, return_when=FIRST_COMPLETED)
            told += sum(future.result() for future in done)
            if progress is not None:
                progress(sum(budget_used(study) for study in studies))
    return told
