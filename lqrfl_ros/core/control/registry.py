"""
Controllers by name: ``make_controller(name, params, **options) -> (controller, tuner)``.

``tuner`` is the fuzzy supervisor (a FuzzyTuner) for the LQR-FL variants and None for
the others. ``params`` is the arm model the controller is designed on (ArmParams).
"""

from lqrfl_ros.core.control.baselines import (ComputedTorque, DEFAULT_WN, DEFAULT_ZETA, JointPD,
                                              second_order_gains)
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.fuzzy.inference import paper_tuner


class UnknownControllerError(ValueError):
    """A controller name or option the registry does not know."""


_LQR_OPTIONS = ('feedforward', 'q_diag', 'r')
_BASELINE_OPTIONS = ('kp', 'kd', 'wn', 'zeta')


def _lqr(model, fuzzy):
    def build(params, **options):
        tuner = paper_tuner() if fuzzy else None
        return LqrController(model=model, params=params, **options), tuner
    return build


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


# name -> (builder, accepted options, one-line description for reports).
_REGISTRY = {
    'lqr_paper': (_lqr('paper', False), _LQR_OPTIONS,
                  'LQR on the paper model (Eq. 22-23), fixed weights Q = diag(1, 1, 0, 0), R = 1'),
    'lqrfl_paper': (_lqr('paper', True), _LQR_OPTIONS,
                    'LQR on the paper model, weights from the fuzzy supervisor (LQR-FL)'),
    'lqr_exact': (_lqr('exact', False), _LQR_OPTIONS + ('relinearize_period',),
                  'LQR on Eq. 9 linearized along the reference, fixed weights'),
    'lqrfl_exact': (_lqr('exact', True), _LQR_OPTIONS + ('relinearize_period',),
                    'LQR on Eq. 9 linearized along the reference, fuzzy weights'),
    'pd': (_pd, _BASELINE_OPTIONS,
           'joint PD, Kp_i = M_ii(0) wn^2, Kd_i = 2 zeta wn M_ii(0), wn = 2 pi 1.5 rad/s, '
           'zeta = 1'),
    'computed_torque': (_computed_torque, _BASELINE_OPTIONS,
                        'computed torque, PD outer loop wn = 2 pi 1.5 rad/s, zeta = 1'),
}

CONTROLLER_NAMES = tuple(_REGISTRY)


def _entry(name):
    if name not in _REGISTRY:
        raise UnknownControllerError(f'unknown controller {name!r}; known: '
                                     f'{list(CONTROLLER_NAMES)}')
    return _REGISTRY[name]


def controller_options(name):
    """Return the option names ``make_controller`` accepts for controller ``name``."""
    return _entry(name)[1]


def describe_controller(name):
    """Return a one-line description of controller ``name``."""
    return _entry(name)[2]


def make_controller(name, params, **options):
    """
    Return ``(controller, tuner_or_None)`` for the registered controller ``name``.

    Options: ``feedforward``, ``q_diag``, ``r`` for every LQR, ``relinearize_period`` for
    the ``exact`` ones (see LqrController); ``kp``, ``kd`` (explicit gains) or ``wn``,
    ``zeta`` (the design rule) for ``pd`` and ``computed_torque``.

    :raises UnknownControllerError: for an unknown name or option, listing the known ones.
    """
    build, accepted, _ = _entry(name)
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise UnknownControllerError(f'controller {name!r} does not take {unknown}; it takes '
                                     f'{list(accepted)}')
    return build(params, **options)
