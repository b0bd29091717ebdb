"""
The tuned controller as files the node suite and the experiments take as they are.

For the LQR designs, ``DIR/<label>/best.yaml`` is a ROS 2 params file: for LQR the
``lqr_controller`` weights, for LQR-FL the supervisor's ``rule_base`` pointing to
``rule_base.yaml`` beside it (the paper's layout on the tuned ranges, and rules). Both
set the controller's fixed options (feedforward, ...), ``model`` and ``supervisor`` too,
so running the file with another controller is refused with a clear message rather than
half applied. Joint PD and computed torque have
no node; their ``controller.yaml`` is an entry for an experiment's ``controllers`` list.
"""

from pathlib import Path

from lqrfl_ros.core.control.registry import get_controller, lqr_name
from lqrfl_ros.suite.params_files import params_file_text
from lqrfl_ros.tuning.space import controller_of
from lqrfl_ros.tuning.study import trial_cost
import yaml


def _header(label, trial, seed, trials):
    return (f'# lqrfl tune: the best trial of {label} (seed {seed}, trial {trial.number}, '
            f'training cost {trial_cost(trial):.6g}) of {trials} trials per seed.\n')


def write_best(directory, controller, trial, seed, trials, item):
    """
    Write the files of ``item`` (a Candidate, the best trial's) into ``directory``.

    ``controller``: the tuned controller, a registry name or ControllerSpec.

    :returns: the paths written, the one to run first.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    spec = controller_of(controller)
    name = spec.name
    entry = get_controller(name)
    header = _header(spec.label, trial, seed, trials)
    if entry.model is None:
        path = directory / 'controller.yaml'
        path.write_text(header + '# An entry of an experiment or campaign `controllers:` '
                                 'list.\n' + yaml.safe_dump(
                                     [{'controller': name, 'label': f'{spec.label}_tuned',
                                       **item.options}], sort_keys=False))
        return [path]
    path = directory / 'best.yaml'
    # The LQR designs by model and supervisor (as lqrfl run's parameters have them), others
    # by name.
    controller = ({'model': entry.model, 'supervisor': entry.supervised}
                  if name == lqr_name(entry.supervised, entry.model) else {'controller': name})
    controller.update(spec.options)
    parameters = {'lqr_controller': controller}
    written = [path]
    if entry.supervised:
        rules = directory / 'rule_base.yaml'
        text = yaml.safe_dump(item.rule_base, sort_keys=False, default_flow_style=None)
        rules.write_text(header + '# A rule base of fuzzy_supervisor (parameter rule_base), '
                                  'laid out as config/fuzzy.yaml.\n' + text)
        parameters['fuzzy_supervisor'] = {'rule_base': str(rules.resolve())}
        written.append(rules)
    else:
        controller.update(q_diag=list(item.options['q_diag']), r=item.options['r'])
    path.write_text(header + f'# Run it: lqrfl run --controller {name} --params-file {path}\n'
                    + params_file_text(parameters))
    return written
