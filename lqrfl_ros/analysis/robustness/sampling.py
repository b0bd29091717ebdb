"""
The sampled arms of a campaign: sample ``i`` of seed ``s``, its arm, noise, pulse and seed.

Sample ``i`` of seed ``s`` is drawn by generators seeded with ``(s, i, parameter)`` alone,
so it is the same arm whatever the number of samples, the chunking or the workers, and
every controller and scenario sees the same N arms (common random numbers).
"""

from dataclasses import dataclass
import math

from lqrfl_ros.analysis.robustness.parameters import (ARM_FIELDS, DRIVE_FIELDS,
                                                      INTEGER_FIELDS, NOISE_FIELDS,
                                                      PARAMETERS, PULSE_FIELDS)
from lqrfl_ros.core.arm.drive import DriveParams
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.sim.scenarios import Disturbance
import numpy as np


def nominal_values(campaign, scenario):
    """Return every parameter's nominal value: the model arm's, the scenario's."""
    values = dict(scenario.arm_params(campaign.model_params).as_dict(), payload=0.0,
                  **vars(scenario.drive))
    values['noise_q_deg'] = math.degrees(scenario.noise_std[0])
    values['noise_dq_deg'] = math.degrees(scenario.noise_std[2])
    pulse = scenario.disturbance or Disturbance()
    values.update(disturbance_torque=float(pulse.torque[0]), disturbance_start=pulse.start,
                  disturbance_duration=pulse.duration)
    return values


@dataclass(frozen=True)
class SampleInputs:
    """What one sample changes in a run: the arm, its drive, the noise, the pulse, the seed."""

    index: int
    values: dict
    plant: ArmParams
    noise_std: tuple
    disturbance: Disturbance
    seed: int
    drive: DriveParams = DriveParams()


def noise_seed(seed, index):
    """Return the measurement-noise seed of sample ``index`` (-1: the nominal run)."""
    if index < 0:
        return seed
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def sample_inputs(campaign, scenario, index):
    """
    Return the :class:`SampleInputs` of sample ``index`` of ``scenario`` (-1: nominal).

    Each uncertain parameter is drawn by its own generator, seeded ``(seed, index,
    position in PARAMETERS)``, around the scenario's arm (its own terms, a vertical arm's
    gravity, included) and drive. The scenario's payload factor applies to the drawn arm,
    then the payload mass; drawn noise levels and pulses replace the scenario's.
    """
    values = nominal_values(campaign, scenario)
    if index >= 0:
        for name, distribution in campaign.uncertain:
            rng = np.random.default_rng([campaign.seed, index, PARAMETERS.index(name)])
            values[name] = float(distribution.draw(rng, values[name]))
            if name in INTEGER_FIELDS:
                values[name] = int(round(values[name]))
    plant = scenario.plant_params(ArmParams(**{key: values[key] for key in ARM_FIELDS}))
    if values['payload'] > 0.0:
        plant = plant.with_tip_mass(values['payload'])
    names = set(campaign.uncertain_names) if index >= 0 else set()
    noise = scenario.noise_std
    if names & set(NOISE_FIELDS):
        q_std, dq_std = math.radians(values['noise_q_deg']), math.radians(values['noise_dq_deg'])
        noise = (q_std, q_std, dq_std, dq_std)
    pulse = scenario.disturbance
    if names & set(PULSE_FIELDS):
        torque = values['disturbance_torque']
        pulse = Disturbance((torque, torque), values['disturbance_start'],
                            values['disturbance_duration'])
    drive = DriveParams(**{key: values[key] for key in DRIVE_FIELDS})
    return SampleInputs(index, values, plant, tuple(noise), pulse,
                        noise_seed(campaign.seed, index), drive)
