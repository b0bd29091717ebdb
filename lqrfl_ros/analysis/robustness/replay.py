"""One sample through the scalar ``simulate`` beside the batched loop, compared."""

import math

from lqrfl_ros.analysis.robustness.chunks import Chunk, run_chunk, run_options
from lqrfl_ros.analysis.robustness.metrics import (metric_columns, METRICS, offline_metrics,
                                                   STEP_METRICS)
from lqrfl_ros.analysis.robustness.parameters import PARAMETERS
from lqrfl_ros.analysis.robustness.sampling import sample_inputs
from lqrfl_ros.core.control.registry import make_controller
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.simulation import simulate
import numpy as np


def replay(campaign, index, write=print, rtol=1e-9, atol=1e-12):
    """
    Run one sample through the scalar ``simulate`` and the batched loop; compare.

    Sample ``index`` of every selected scenario and controller: both metric sets are
    written, and the result says whether they agree (within ``rtol``, ``atol``; NaN
    equals NaN; both failing agrees).
    """
    agree = True
    for i, scenario in enumerate(campaign.scenarios):
        model = scenario.arm_params(campaign.model_params)
        sample = sample_inputs(campaign, scenario, index)
        write(f'sample {index} of seed {campaign.seed} on {scenario.name}: ' + ', '.join(
            f'{name} {sample.values[name]:.6g}' for name in PARAMETERS))
        for j, spec in enumerate(campaign.controllers):
            reference = scenario.reference(model)
            scalar_error = None
            try:
                controller, tuner = make_controller(spec.name, model,
                                                    **run_options(campaign, scenario, spec))
                run = simulate(sample.plant, reference, controller, scenario.duration,
                               rates=campaign.rates, tuner=tuner,
                               x0=scenario.initial_state_for(reference),
                               tau_max=campaign.tau_max, disturbance=sample.disturbance,
                               noise_std=np.array(sample.noise_std), seed=sample.seed,
                               drive=sample.drive, engine=campaign.engine)
                scalar = metric_columns(offline_metrics(run, reference, campaign.tau_max),
                                        isinstance(reference, JointStep))
            except ValueError as exc:
                scalar, scalar_error = None, f'{type(exc).__name__}: {exc}'
            batch = run_chunk(campaign, Chunk(i, j, index, index + 1, False, ()))
            write(f'  {spec.label}:')
            if scalar is None or batch.errors[0] is not None:
                same = (scalar is None) == (batch.errors[0] is not None)
                write(f'    scalar: {scalar_error or "ran"}; batched: '
                      f'{batch.errors[0] or "ran"} -> {"agree" if same else "DIFFER"}')
                agree &= same
                continue
            for key, header, _ in METRICS + STEP_METRICS:
                if key not in scalar:
                    continue
                a, b = float(scalar[key]), float(batch.columns[key][0])
                same = (math.isnan(a) and math.isnan(b)) or abs(a - b) <= atol + rtol * abs(a)
                agree &= same
                write(f'    {header:20s} scalar {a:.12g}  batched {b:.12g}'
                      + ('' if same else '  DIFFER'))
    return agree
