"""
The controllers by name: one registry for every command, the node suite and the reports.

Each entry declares one controller: the name used everywhere (``lqrfl_paper``, ``pd``,
...), the paper's label of its family (``LQR``, ``LQR-FL``; Table 4 is written with
these), its class (a :class:`~lqrfl_ros.core.control.controller.Controller`, which runs
one loop or N), its options with their types, defaults and ranges (:class:`Option`, plain
data a ROS node can declare as parameters), its tuning space (:class:`TuningSpace`), the
linear model an LQR design uses, and whether the fuzzy supervisor retunes it.

- ``make_controller(name, params, **options) -> (controller, tuner)`` builds one loop;
  ``tuner`` is the fuzzy supervisor (a FuzzyTuner) for the supervised designs and None
  for the others. ``params`` is the arm model the controller is designed on (ArmParams).
- ``make_batch_controller(name, params, options)`` builds the same controller for N closed
  loops at once (``Controller.stack``), each designed on its own entry of ``params``, for
  ``core/sim/batch.py``.
- ``get_controller(name).parameter_options(values)`` turns the values of the entry's
  options as a node holds them (unset ones None or empty) into ``make_controller``
  options.

``lqr_flmean`` (``lqr_flmean_exact``) is plain LQR whose fixed weights are the time
average of those the supervisor produced with ``lqrfl_paper`` (``lqrfl_exact``) in the
same run: it tells what the online adaptation adds from what different average weights
add. Its weights depend on the scenario, so it is built with them given
(``core/sim/mean_weights.py`` finds them); ``weights_of`` names the supervised twin.

Adding a controller is one class (``core/control/``) and one entry in ``_ENTRIES``.
"""

from dataclasses import dataclass

from lqrfl_ros.core.arm.linear_models import check_model_name
from lqrfl_ros.core.control.baselines import (ComputedTorque, DEFAULT_WN, DEFAULT_ZETA, JointPD,
                                              second_order_gains)
from lqrfl_ros.core.control.lqi import DEFAULT_QI, DEFAULT_TORQUE_LIMIT, LqiController
from lqrfl_ros.core.control.lqr import LqrController, NOMINAL_Q_DIAG, NOMINAL_R
from lqrfl_ros.core.fuzzy.inference import paper_tuner


class UnknownControllerError(ValueError):
    """A controller name or option the registry does not know."""


@dataclass(frozen=True)
class Option:
    """
    One option of a controller, as ``make_controller`` takes it and a node declares it.

    ``kind`` is ``'bool'``, ``'double'`` or ``'double_array'`` (then ``size`` values);
    ``lo`` and ``hi`` bound a number or every element of an array (None: unbounded).
    A default of None means unset: the controller then uses what ``description`` says.
    """

    name: str
    kind: str
    default: object
    description: str
    lo: float = None
    hi: float = None
    size: int = None


@dataclass(frozen=True)
class TuningSpace:
    """
    What ``lqrfl tune`` searches for a controller.

    ``bounds`` names the table of ``Tuning.bounds`` the ranges come from, ``dimensions``
    the tuned names in sampling order (log-uniform each) and ``to_options`` turns a point
    (name -> value) into ``make_controller`` options. A supervised design searches its
    rule base instead (``tuning/space.py``): ``bounds`` is ``'fuzzy'``, the rest empty.
    """

    bounds: str
    dimensions: tuple = ()
    to_options: object = None


def _weight_options(values):
    return {'q_diag': [float(values[key]) for key in ('q1', 'q2', 'q3', 'q4')],
            'r': float(values['r'])}


def _gain_options(values):
    return {'kp': [float(values['kp1']), float(values['kp2'])],
            'kd': [float(values['kd1']), float(values['kd2'])]}


_LQR_SPACE = TuningSpace('lqr', ('q1', 'q2', 'q3', 'q4', 'r'), _weight_options)
_FUZZY_SPACE = TuningSpace('fuzzy')
_GAINS = ('kp1', 'kp2', 'kd1', 'kd2')

_LQR_OPTIONS = (
    Option('feedforward', 'bool', False, 'add M(q_ref) ddq_ref + V dq_ref to the feedback'),
    Option('sample_period', 'double', None, 'accept a gain only if it also stabilizes the '
           'design model sampled at this period (s) with a zero-order hold (unset: no such '
           'check; the controller node sets it from control_rate)', lo=1e-6, hi=10.0),
    Option('q_diag', 'double_array', list(NOMINAL_Q_DIAG), 'diagonal of Q = diag(q1..q4), '
           'each >= 0', lo=0.0, hi=1e6, size=4),
    Option('r', 'double', NOMINAL_R, 'R = r I (> 0)', lo=1e-9, hi=1e6),
    Option('gravity_compensation', 'bool', False, "add the design model's gravity torques "
           "g(q) at the measured q; the 'exact' model is then linearized without gravity"),
    Option('friction_feedforward', 'bool', False, "add the design model's friction at the "
           'reference rate, f(dq_ref): viscous and smooth Coulomb'),
)
_RELINEARIZE = Option('relinearize_period', 'double', 0.01,
                      "re-linearization period of the 'exact' model (s)", lo=1e-4, hi=1e3)
_INTEGRAL_OPTIONS = (
    Option('qi', 'double_array', list(DEFAULT_QI), 'integral weights of Q per joint, on '
           'w = integral of (q_ref - q) dt (each > 0; the supervisor leaves them)',
           lo=1e-9, hi=1e6, size=2),
    Option('torque_limit', 'double', DEFAULT_TORQUE_LIMIT, 'anti-windup: the command (N m) '
           'beyond which a step that would push it further does not integrate (the '
           "plant's tau_max)", lo=1e-6, hi=1e6),
)
_BASELINE_OPTIONS = (
    Option('kp', 'double_array', None, 'proportional gains per joint (unset: the wn, zeta '
           'rule; give kd too)', lo=0.0, hi=1e6, size=2),
    Option('kd', 'double_array', None, 'derivative gains per joint (unset: the wn, zeta '
           'rule; give kp too)', lo=0.0, hi=1e6, size=2),
    Option('wn', 'double', DEFAULT_WN, 'natural frequency of the error response (rad/s), '
           'used without kp, kd', lo=1e-3, hi=1e4),
    Option('zeta', 'double', DEFAULT_ZETA, 'damping ratio of the error response, used '
           'without kp, kd', lo=1e-3, hi=100.0),
)
# The paper's names of the two designs it compares.
LQR_LABEL, LQRFL_LABEL = 'LQR', 'LQR-FL'
# The same designs with integral action.
LQI_LABEL, LQIFL_LABEL = 'LQI', 'LQI-FL'
# The fixed-weight LQR on the supervisor's average weights.
MEAN_LABEL = 'LQR-FLmean'


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller."""

    name: str
    label: str
    build: object
    #: The :class:`Option` s ``make_controller`` takes, also the ROS parameters it takes.
    parameters: tuple
    description: str
    #: The controller class ``build`` makes; its ``stack`` runs N loops.
    controller: type
    tuning: TuningSpace
    model: str = None
    supervised: bool = False
    #: Whether the design has an integrator per joint (LQI).
    integral: bool = False
    #: The supervised controller whose time-average weights this one uses, if any.
    weights_of: str = None

    @property
    def options(self):
        """Return the option names ``make_controller`` accepts."""
        return tuple(option.name for option in self.parameters)

    def parameter_options(self, values):
        """
        Return ``make_controller`` options from ``values`` (option name -> value).

        Names that are not options, and values left unset (None or an empty array), are
        left out, so the controller uses its own choice there.
        """
        return {option.name: values[option.name] for option in self.parameters
                if values.get(option.name) is not None
                and not (option.kind == 'double_array' and len(values[option.name]) == 0)}


def _lqr(model, supervised, controller=LqrController):
    def build(params, **options):
        tuner = paper_tuner() if supervised else None
        return controller(model=model, params=params, **options), tuner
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
    return ControllerEntry(name, MEAN_LABEL, _mean_of(twin.name, twin.model), twin.parameters,
                           description, LqrController, _LQR_SPACE, model=twin.model,
                           weights_of=twin.name)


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


def _pd(gravity_compensation):
    def build(params, **options):
        gains = _explicit_gains(options)
        if gains is None:
            return JointPD.from_bandwidth(params, options.get('wn', DEFAULT_WN),
                                          options.get('zeta', DEFAULT_ZETA),
                                          gravity_compensation), None
        return JointPD(*gains, design_params=params,
                       gravity_compensation=gravity_compensation), None
    return build


def _computed_torque(params, **options):
    gains = _explicit_gains(options)
    if gains is None:
        gains = second_order_gains(options.get('wn', DEFAULT_WN),
                                   options.get('zeta', DEFAULT_ZETA))
    return ComputedTorque(params, *gains), None


def lqr_name(supervised, model, integral=False):
    """
    Return the registry name of the LQR design on ``model``, fuzzy-tuned or not.

    ``integral``: the LQI design (integral action), ``lqi_<model>``, ``lqrfl_lqi_<model>``.
    """
    family = ('lqrfl_lqi' if supervised else 'lqi') if integral else (
        'lqrfl' if supervised else 'lqr')
    return f'{family}_{check_model_name(model)}'


def _lqr_entry(supervised, model, description, integral=False):
    options = _LQR_OPTIONS + ((_RELINEARIZE,) if model == 'exact' else ())
    controller = LqiController if integral else LqrController
    label = (LQIFL_LABEL if supervised else LQI_LABEL) if integral else (
        LQRFL_LABEL if supervised else LQR_LABEL)
    return ControllerEntry(lqr_name(supervised, model, integral), label,
                           _lqr(model, supervised, controller),
                           options + (_INTEGRAL_OPTIONS if integral else ()), description,
                           controller, _FUZZY_SPACE if supervised else _LQR_SPACE,
                           model=model, supervised=supervised, integral=integral)


_ENTRIES = (
    _lqr_entry(False, 'paper', 'LQR on the paper model (Eq. 22-23), fixed weights '
                               'Q = diag(1, 1, 0, 0), R = 1'),
    _lqr_entry(True, 'paper', 'LQR on the paper model, weights from the fuzzy supervisor '
                              '(LQR-FL)'),
    _lqr_entry(False, 'exact', 'LQR on Eq. 9 linearized along the reference, fixed weights'),
    _lqr_entry(True, 'exact', 'LQR on Eq. 9 linearized along the reference, fuzzy weights'),
    ControllerEntry('pd', 'PD', _pd(False), _BASELINE_OPTIONS,
                    'joint PD, Kp_i = M_ii(0) wn^2, Kd_i = 2 zeta wn M_ii(0), '
                    'wn = 2 pi 1.5 rad/s, zeta = 1', JointPD,
                    TuningSpace('pd', _GAINS, _gain_options)),
    ControllerEntry('computed_torque', 'CT', _computed_torque, _BASELINE_OPTIONS,
                    'computed torque on the whole model (gravity, friction, armature), PD '
                    'outer loop wn = 2 pi 1.5 rad/s, zeta = 1',
                    ComputedTorque, TuningSpace('computed_torque', _GAINS, _gain_options)),
    ControllerEntry('pd_gravity', 'PD+G', _pd(True), _BASELINE_OPTIONS,
                    "joint PD as pd plus the design model's gravity torques g(q)", JointPD,
                    TuningSpace('pd', _GAINS, _gain_options)),
    _lqr_entry(False, 'paper', 'LQI: LQR on the paper model with an integrator per joint, '
                               'fixed weights', integral=True),
    _lqr_entry(True, 'paper', 'LQI on the paper model, weights from the fuzzy supervisor '
                              '(the integral weights qi fixed)', integral=True),
    _lqr_entry(False, 'exact', 'LQI on Eq. 9 linearized along the reference, fixed weights',
               integral=True),
    _lqr_entry(True, 'exact', 'LQI on Eq. 9 linearized along the reference, fuzzy weights',
               integral=True),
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

    Options: ``feedforward``, ``q_diag``, ``r``, ``sample_period``,
    ``gravity_compensation``, ``friction_feedforward`` for every LQR,
    ``relinearize_period`` for the ``exact`` ones (see LqrController), ``qi`` and
    ``torque_limit`` for the LQI ones (LqiController); ``kp``, ``kd`` (explicit gains) or
    ``wn``, ``zeta`` (the design rule) for ``pd``, ``pd_gravity`` and ``computed_torque``.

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
    Return ``(controller, tuner_or_None)``: controller ``name`` for N closed loops.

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
    return get_controller(name).controller.stack(controllers), tuner
