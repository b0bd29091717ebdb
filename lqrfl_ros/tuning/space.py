"""
The search space of each controller family, and a point of it as a controller.

- LQR (``lqr_paper``, ``lqr_exact``): ``q1..q4`` and ``r``, log-uniform.
- LQR-FL (``lqrfl_*``): the output ranges of Table 3, two numbers each: the geometric
  middle ``<out>_mid`` of ``[lo, hi]`` (within the LQR bound of the same weight) and the
  ratio ``<out>_ratio = hi / lo``, both log-uniform; the sets keep the paper's layout
  (``core/fuzzy/layout.py``). With ``rules`` also the input ranges (``e_lo`` ...,
  uniform) and the 25 rule consequents (``rule_<e>_<de>_<out>``, one of S, M, B each), as
  MATLAB's ``tunefis`` tunes the sets and then learns the rules.
- Joint PD and computed torque: ``kp1, kp2, kd1, kd2``, log-uniform.

Each registry entry declares its space (``registry.TuningSpace``): the bounds table, the
tuned names and how a point becomes options; only the supervised designs' rule-base space
is built here. A point is a mapping name -> value; :func:`candidate` turns it into the
registry options (and the rule-base mapping of an LQR-FL) that the batched loop runs.

A tuned controller is a registry name or an entry as a campaign lists it (a
:class:`~lqrfl_ros.analysis.experiment.ControllerSpec`: ``{controller: NAME, label: L,
option: value}``); its options are fixed, set in every trial besides the tuned ones.
"""

from dataclasses import dataclass
import math

from lqrfl_ros.analysis.experiment import controller_spec, ControllerSpec
from lqrfl_ros.core.config_paths import config_path, read_yaml_file
from lqrfl_ros.core.control.registry import get_controller, REGISTRY
from lqrfl_ros.core.fuzzy.layout import INPUT_SETS, OUTPUT_SETS, rule_base_data
from lqrfl_ros.core.fuzzy.rule_base import INPUT_NAMES, OUTPUT_NAMES

FAMILIES = ('lqr', 'fuzzy', 'pd', 'computed_torque')
# The bounds tables of the rule-base space, beside the registry's: one ratio range for
# every output, and the range of each end of each input's range.
RULE_BASE_BOUNDS = {'ratio': None,
                    'inputs': tuple(f'{var}_{end}' for var in INPUT_NAMES
                                    for end in ('lo', 'hi'))}


def bound_groups():
    """
    Return the tables of ``Tuning.bounds``: name -> the names it bounds (None: one range).

    The registry's spaces declare theirs (``TuningSpace.bounds`` and ``dimensions``); the
    rule-base space adds :data:`RULE_BASE_BOUNDS` and bounds each output's middle by the
    ``lqr`` table.
    """
    groups = {}
    for entry in REGISTRY.values():
        if entry.tuning.dimensions and groups.setdefault(
                entry.tuning.bounds, entry.tuning.dimensions) != entry.tuning.dimensions:
            raise TypeError(f'bounds table {entry.tuning.bounds!r} is declared twice, '
                            'differently: one table, one set of names')
    return {**groups, **RULE_BASE_BOUNDS}


@dataclass(frozen=True)
class Dimension:
    """One tuned parameter: a range (log-uniform or uniform) or a set of choices."""

    name: str
    low: float = None
    high: float = None
    log: bool = True
    choices: tuple = None


@dataclass(frozen=True)
class Candidate:
    """A controller to run: registry ``name``, its ``options``, an LQR-FL's rule base."""

    name: str
    options: dict
    rule_base: dict = None


def controller_of(controller):
    """Return the ControllerSpec of a registry name, a ``{controller: ...}`` entry or a spec."""
    return controller if isinstance(controller, ControllerSpec) else controller_spec(controller)


def tuned_options(name):
    """
    Return the options of controller ``name`` that its tuning sets, so none can be fixed.

    A point of a fixed-weight space sets the options ``TuningSpace.to_options`` makes of
    it; a supervised design's weights are the supervisor's (``q_diag``, ``r``).
    """
    space = get_controller(name).tuning
    if space.to_options is None:
        return ('q_diag', 'r')
    return tuple(space.to_options(dict.fromkeys(space.dimensions, 1.0)))


def family(name):
    """Return the search-space family of registry controller ``name`` (its bounds table)."""
    return get_controller(name).tuning.bounds


def paper_rule_data():
    """Return the package's rule base (``config/fuzzy.yaml``) as a mapping."""
    return read_yaml_file(config_path('fuzzy.yaml'))


def search_space(bounds, name, rules=False):
    """Return the :class:`Dimension` s tuned for controller ``name`` (``Tuning.bounds``)."""
    tuning = get_controller(name).tuning
    if rules and tuning.bounds != 'fuzzy':
        raise ValueError(f'rules are tuned only for LQR-FL, and {name} is {tuning.bounds}')
    if tuning.dimensions:
        return tuple(Dimension(key, *bounds[tuning.bounds][key]) for key in tuning.dimensions)
    space = []
    for output in OUTPUT_NAMES:
        space += [Dimension(f'{output}_mid', *bounds['lqr'][output]),
                  Dimension(f'{output}_ratio', *bounds['ratio'])]
    if rules:
        space += [Dimension(key, *value, log=False) for key, value in bounds['inputs'].items()]
        space += [Dimension(f'rule_{e}_{de}_{output}', choices=OUTPUT_SETS)
                  for e in INPUT_SETS for de in INPUT_SETS for output in OUTPUT_NAMES]
    return tuple(space)


def output_range(values, output):
    """Return ``(lo, hi)`` of ``output`` from its middle and ratio in ``values``."""
    middle, ratio = values[f'{output}_mid'], values[f'{output}_ratio']
    half = math.sqrt(ratio)
    return middle / half, middle * half


def candidate(controller, values, base_rules=None):
    """
    Return the :class:`Candidate` of ``controller`` (:func:`controller_of`) at ``values``.

    Its options are the controller's fixed ones and those of the point.

    :param base_rules: the rule-base mapping the tuned ranges and rules replace parts of
        (default: the paper's).
    """
    spec = controller_of(controller)
    tuning = get_controller(spec.name).tuning
    if tuning.to_options is not None:
        return Candidate(spec.name, {**spec.options, **tuning.to_options(values)})
    inputs = {var: (values[f'{var}_lo'], values[f'{var}_hi']) for var in ('e', 'de')
              if f'{var}_lo' in values}
    rules = {(e, de): tuple(values[f'rule_{e}_{de}_{output}'] for output in OUTPUT_NAMES)
             for e in INPUT_SETS for de in INPUT_SETS if f'rule_{e}_{de}_q1' in values}
    data = rule_base_data(base_rules if base_rules is not None else paper_rule_data(),
                          input_ranges=inputs,
                          output_ranges={output: output_range(values, output)
                                         for output in OUTPUT_NAMES},
                          rules=rules)
    return Candidate(spec.name, dict(spec.options), data)
