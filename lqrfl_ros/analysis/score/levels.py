"""
What a level changes in a rollout: the arm, the drive, the noise or a torque pulse.

Every other term stays the arm's own (the score file's ``scenario``: for ``real_motors``
its friction, rotor inertias, torque lag, delay and encoder), and the controller keeps the
nominal model. A rollout is one repetition of one level; its seed is drawn from the file's
seed, the category, the parameter, the level and the repetition alone
(:func:`rollout_seed`), so every controller and reference sees the same noise and pulses,
whatever the workers.
"""

from dataclasses import dataclass

from lqrfl_ros.analysis.robustness.parameters import ARM_FIELDS, DRIVE_FIELDS
from lqrfl_ros.analysis.robustness.sampling import nominal_values, SampleInputs
from lqrfl_ros.analysis.score.errors import ScoreError
from lqrfl_ros.core.arm.drive import DriveParams, TORQUE_NOISE_STREAM
from lqrfl_ros.core.arm.dynamics import ArmParams, check_physics_step
from lqrfl_ros.core.sim.scenarios import Disturbance
import numpy as np

#: The categories, in the order of the leaderboard, with the unit of their levels.
UNITS = {'model_inaccuracy': 'x nominal', 'velocity_noise': 'rad/s std',
         'torque_noise': 'N m std', 'torque_response': 'ms time constant',
         'time_delay': 'ms', 'perturbation': 'N m pulse'}
CATEGORIES = tuple(UNITS)
#: The arm parameters the model inaccuracy may scale, one at a time: masses, centres of
#: mass, inertias, friction (viscous, Coulomb) and rotor inertias (armature).
MODEL_PARAMETERS = ('m1', 'm2', 'r1', 'r2', 'iz1', 'iz2', 'b1', 'b2', 'fc1', 'fc2', 'ir1',
                    'ir2')
# The generator stream of a pulse's signs and start, beside the noise streams of a seed
# (the measurement noise's, the drive's torque noise's: core/arm/drive.py).
PULSE_STREAM = TORQUE_NOISE_STREAM + 1


@dataclass(frozen=True)
class Rollout:
    """Repetition ``repetition`` of ``level`` (a config ``Level``)."""

    level: object
    repetition: int


def rollouts(config):
    """Return every rollout of the file, category by category, level by level."""
    return tuple(Rollout(level, repetition) for category in config.categories
                 for level in category.levels for repetition in range(category.repetitions))


def rollout_seed(config, rollout):
    """Return the seed of ``rollout``: of the file's seed and the rollout's place alone."""
    level = rollout.level
    parameter = -1 if level.parameter is None else MODEL_PARAMETERS.index(level.parameter)
    return int(np.random.SeedSequence(
        [config.seed, CATEGORIES.index(level.category), parameter + 1, level.index,
         rollout.repetition]).generate_state(1)[0])


def _category(config, name):
    return next(category for category in config.categories if category.name == name)


def rollout_inputs(config, scenario, rollout):
    """
    Return the :class:`SampleInputs` of ``rollout`` on ``scenario`` (a reference's).

    ``model_inaccuracy`` scales its parameter of the arm; ``velocity_noise`` is the std of
    both rate measurements; ``torque_noise`` the drive's torque noise; ``torque_response``
    the drive's torque lag (ms); ``time_delay`` its measurement delay (ms, whole physics
    steps); ``perturbation`` the torque of one pulse on each joint, its sign on each joint
    and its start drawn per repetition.
    """
    level, seed = rollout.level, rollout_seed(config, rollout)
    values = nominal_values(config, scenario)
    noise, pulse = scenario.noise_std, scenario.disturbance
    if level.category == 'model_inaccuracy':
        values[level.parameter] *= level.value
    elif level.category == 'velocity_noise':
        noise = (noise[0], noise[1], level.value, level.value)
    elif level.category == 'torque_noise':
        values['torque_noise'] = level.value
    elif level.category == 'torque_response':
        values['torque_lag'] = level.value * 1e-3
    elif level.category == 'time_delay':
        values['delay_steps'] = int(round(level.value * 1e-3 * config.rates.physics))
    else:
        category = _category(config, 'perturbation')
        rng = np.random.default_rng([seed, PULSE_STREAM])
        signs = rng.choice((-1.0, 1.0), size=2)
        start = float(rng.uniform(*category.pulse_start))
        pulse = Disturbance(tuple(level.value * signs), start, category.pulse_duration)
    plant = scenario.plant_params(ArmParams(**{key: values[key] for key in ARM_FIELDS}))
    drive = DriveParams(**{key: values[key] for key in DRIVE_FIELDS})
    return SampleInputs(level.index, values, plant, tuple(noise), pulse, seed, drive)


def check_plants(config, all_rollouts):
    """
    Raise ScoreError naming the parameter if RK4 cannot integrate a rollout's arm.

    Less inertia or more friction makes the friction stiffer; past the bound of
    ``dynamics.check_physics_step`` the physics rate is too low for the arm.
    """
    scenario = config.references[0]
    for rollout in all_rollouts:
        level = rollout.level
        if level.category != 'model_inaccuracy' or rollout.repetition:
            continue
        try:
            check_physics_step(rollout_inputs(config, scenario, rollout).plant,
                               1.0 / config.rates.physics)
        except ValueError as exc:
            raise ScoreError(f'categories.model_inaccuracy.parameters.{level.parameter}: at '
                             f'x {level.value:g}, {exc}') from None
