"""
The controllers by name: one registry for every command, the node suite and the reports.

Each entry has the name used everywhere (``lqrfl_paper``, ``pd``, ...), the paper's label
of its family (``LQR``, ``LQR-FL``; Table 4 is written with these), the linear model an
LQR design uses, and whether the fuzzy supervisor retunes it. ``make_controller(name,
params, **options) -> (controller, tuner)`` builds one; ``tuner`` is the fuzzy supervisor
(a FuzzyTuner) for the supervised designs and None for the others. ``params`` is the arm
model the controller is designed on (ArmParams). ``make_batch_controller(name, params)``
builds the same controller for N closed loops at once (``core/control/batch.py``), each
designed on its own entry of ``params``, for ``core/sim/batch.py``.

``lqr_flmean`` (``lqr_flmean_exact``) is plain LQR whose fixed weights are the time
average of those the supervisor produced with ``lqrfl_paper`` (``lqrfl_exact``) in the
same run: it tells what the online adaptation adds from what different average weights
add. Its weights depend on the scenario, so it is built with them given
(``core/sim/mean_weights.py`` finds them); ``weights_of`` names the supervised twin.
"""

from dataclasses import dataclass

from lqrfl_ros.core.arm.linear_models import check_model_name
from lqrfl_ros.core.control.baselines import (ComputedTorque, DEFAULT_WN, DEFAULT_ZETA, JointPD,
                                              second_order_gains)
from lqrfl_ros.core.control.batch import ComputedTorqueBatch, JointPDBatch, LqrBatch
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.fuzzy.inference import paper_tuner


class UnknownControllerError(ValueError):
    """A controller name or option the registry does not know."""


_LQR_OPTIONS = ('feedforward', 'q_diag', 'r', 'sample_period')
_EXACT_OPTIONS = _LQR_OPTIONS + ('relinearize_period',)
_BASELINE_OPTIONS = ('kp', 'kd', 'wn', 'zeta')
# The paper's names of the two designs it compares.
LQR_LABEL, LQRFL_LABEL = 'LQR', 'LQR-FL'
# The fixed-weight LQR on the supervisor's average weights.
MEAN_LABEL = 'LQR-FLmean'


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller."""

    name: str
    label: str
    build: object
    options: tuple
    description: str
    model: str = None
    supervised: bool = False
    #: The batch class that stacks N controllers built by ``build`` (core/control/batch.py).
    batch: type = LqrBatch
    #: The supervised controller whose time-average weights this one uses, if any.
    weights_of: str = None


def _lqr(model, supervised):
    def build(params, **options):
        tuner = paper_tuner() if supervised else None
        return LqrController(model=model, params=params, **options), tuner
    return build


def _mean_of(twin, model):
    build = _lqr(model, supervised=False)

    def mean_build(params, **options):
        missing = [key for key in ('q_diag', 'r') if key not in options]
        if missing:
            raise UnknownControllerError(
                f'this LQR takes the time-average weights of {twin} in the same run: give '
                f'{missing} (core/sim/mean_weights.py finds them for a scenario)')
        return build(params, **options)
    return mean_build


def _mean_entry(twin, name, description):
    return ControllerEntry(name, MEAN_LABEL, _mean_of(twin.name, twin.model), twin.options,
                           description, model=twin.model, weights_of=twin.name)


def _explicit_gains(options):
    """Return ``(kp, kd)`` if the options give them, None to use the rule ``(wn, zeta)``."""
    explicit = {'kp', 'kd'} & set(options)
    rule = {'wn', 'zeta'} & set(options)
    if explicit and rule:
        raise UnknownControllerError(f'give gains kp, kd or the rule wn, zeta, not both; got '
                                     f'{sorted(explicit | rule)}')
    if not explicit:
        return None
    if explicit != {'kp', 'kd'}:
        raise UnknownControllerError(f'give both kp and kd, got only {sorted(explicit)}')
    return options['kp'], options['kd']


def _pd(params, **options):
    gains = _explicit_gains(options)
    if gains is None:
        return JointPD.from_bandwidth(params, options.get('wn', DEFAULT_WN),
                                      options.get('zeta', DEFAULT_ZETA)), None
    return JointPD(*gains, design_params=params), None


def _computed_torque(params, **options):
    gains = _explicit_gains(options)
    if gains is None:
        gains = second_order_gains(options.get('wn', DEFAULT_WN),
                                   options.get('zeta', DEFAULT_ZETA))
    return ComputedTorque(params, *gains), None


def lqr_name(supervised, model):
    """Return the registry name of the LQR design on ``model``, fuzzy-tuned or not."""
    return f'{"lqrfl" if supervised else "lqr"}_{check_model_name(model)}'


def _lqr_entry(supervised, model, description):
    return ControllerEntry(lqr_name(supervised, model), LQRFL_LABEL if supervised else LQR_LABEL,
                           _lqr(model, supervised),
                           _EXACT_OPTIONS if model == 'exact' else _LQR_OPTIONS, description,
                           model=model, supervised=supervised)


_ENTRIES = (
    _lqr_entry(False, 'paper', 'LQR on the paper model (Eq. 22-23), fixed weights '
                               'Q = diag(1, 1, 0, 0), R = 1'),
    _lqr_entry(True, 'paper', 'LQR on the paper model, weights from the fuzzy supervisor '
                              '(LQR-FL)'),
    _lqr_entry(False, 'exact', 'LQR on Eq. 9 linearized along the reference, fixed weights'),
    _lqr_entry(True, 'exact', 'LQR on Eq. 9 linearized along the reference, fuzzy weights'),
    ControllerEntry('pd', 'PD', _pd, _BASELINE_OPTIONS,
                    'joint PD, Kp_i = M_ii(0) wn^2, Kd_i = 2 zeta wn M_ii(0), '
                    'wn = 2 pi 1.5 rad/s, zeta = 1', batch=JointPDBatch),
    ControllerEntry('computed_torque', 'CT', _computed_torque, _BASELINE_OPTIONS,
                    'computed torque, PD outer loop wn = 2 pi 1.5 rad/s, zeta = 1',
                    batch=ComputedTorqueBatch),
)
REGISTRY = {entry.name: entry for entry in _ENTRIES}
REGISTRY.update({entry.name: entry for entry in (
    _mean_entry(REGISTRY['lqrfl_paper'], 'lqr_flmean', 'LQR on the paper model, fixed '
                'weights: the time average of those of lqrfl_paper in the same run'),
    _mean_entry(REGISTRY['lqrfl_exact'], 'lqr_flmean_exact', 'LQR on Eq. 9 linearized along '
                'the reference, fixed weights: the time average of those of lqrfl_exact'))})
CONTROLLER_NAMES = tuple(REGISTRY)


def get_controller(name):
    """
    Return the :class:`ControllerEntry` registered as ``name``.

    :raises UnknownControllerError: listing the known names.
    """
    if name not in REGISTRY:
        raise UnknownControllerError(f'unknown controller {name!r}; known: '
                                     f'{list(CONTROLLER_NAMES)}')
    return REGISTRY[name]


def controller_options(name):
    """Return the option names ``make_controller`` accepts for controller ``name``."""
    return get_controller(name).options


def describe_controller(name):
    """Return a one-line description of controller ``name``."""
    return get_controller(name).description


def make_controller(name, params, **options):
    """
    Return ``(controller, tuner_or_None)`` for the registered controller ``name``.

    Options: ``feedforward``, ``q_diag``, ``r``, ``sample_period`` for every LQR,
    ``relinearize_period`` for the ``exact`` ones (see LqrController); ``kp``, ``kd``
    (explicit gains) or ``wn``, ``zeta`` (the design rule) for ``pd`` and
    ``computed_torque``.

    :raises UnknownControllerError: for an unknown name or option, listing the known ones.
    """
    entry = get_controller(name)
    unknown = sorted(set(options) - set(entry.options))
    if unknown:
        raise UnknownControllerError(f'controller {name!r} does not take {unknown}; it takes '
                                     f'{list(entry.options)}')
    return entry.build(params, **options)


def make_batch_controller(name, params, options=None):
    """
    Return ``(batch controller, tuner_or_None)``: controller ``name`` for N closed loops.

    ``params`` holds the N arm models the loops' controllers are designed on, and
    ``options`` is one mapping of :func:`make_controller` options for every loop, or a
    sequence of N such mappings (for example each loop's own ``q_diag`` and ``r``). Loops
    with equal model and options share one design. Every supervised loop uses one tuner.
    """
    params = list(params)
    per_loop = [options or {}] * len(params) if options is None or isinstance(options, dict) \
        else list(options)
    if len(per_loop) != len(params):
        raise UnknownControllerError(f'give one options mapping or one per loop: '
                                     f'{len(per_loop)} for {len(params)} loops')
    designs, controllers = {}, []
    for model, loop_options in zip(params, per_loop):
        key = (model, repr(sorted(loop_options.items())))
        if key not in designs:
            designs[key] = make_controller(name, model, **loop_options)
        controllers.append(designs[key][0])
    tuner = next(iter(designs.values()))[1] if designs else None
    return get_controller(name).batch(controllers), tuner
