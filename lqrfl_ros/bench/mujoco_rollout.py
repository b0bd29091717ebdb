"""
MuJoCo's open-loop rollout of the arm beside the batched closed loop, on the same arm.

MuJoCo's ``rollout`` module steps many copies of a model from their initial states under
given controls, in C, on one thread here (one MjData). The arm is the ``real_motors``
scenario's as ``model_files.mjcf`` writes it (gravity, viscous friction, armature: what
MuJoCo computes itself), stepped by MuJoCo's RK4 at 1 kHz under random torques. The
batched closed loop runs the same arm with its Coulomb friction and drive (torque lag,
delay, encoder) and LQR-FL closing the loop, in one process. A rollout-step is one
physics step of one rollout in both.
"""

import time

from lqrfl_ros.bench.batch_throughput import batch_run
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.model_files import mjcf
from lqrfl_ros.core.sim.scenarios import get_scenario
import numpy as np

# The arm of config/scenarios.yaml's real_motors: vertical, with the friction and geared
# motors identified on double_pendulum's design C.0, and its drive (lag, delay, encoder).
BUILT_SCENARIO = 'real_motors'
DT = 0.001


def mujoco_rollout_steps_per_s(count=1000, duration=1.0, seed=0):
    """Return MuJoCo's rollout-steps per second for ``count`` rollouts of ``duration`` s."""
    import mujoco
    from mujoco import rollout
    arm = get_scenario(BUILT_SCENARIO).arm_params(ArmParams())
    model = mujoco.MjModel.from_xml_string(mjcf(arm, DT))
    data = mujoco.MjData(model)
    steps = int(round(duration / DT))
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    initial = np.zeros((count, size))
    controls = np.random.default_rng(seed).uniform(-1.0, 1.0, (count, steps, model.nu))
    # A first small rollout builds what MuJoCo caches before anything is timed.
    rollout.rollout(model, data, initial[:2], controls[:2, :10])
    start = time.perf_counter()
    rollout.rollout(model, data, initial, controls)
    return count * steps / (time.perf_counter() - start)


def batch_vs_mujoco(count=1000, duration=1.0):
    """Return both throughputs on the built arm, one process each, and their ratio."""
    wall, steps = batch_run(count, duration, scenario=BUILT_SCENARIO)
    batched = steps / wall
    mujoco_rate = mujoco_rollout_steps_per_s(count, duration)
    return {'mujoco_rollout_steps_per_s': mujoco_rate, 'batch_built_steps_per_s': batched,
            'batch_vs_mujoco': batched / mujoco_rate, 'count': count, 'duration_s': duration,
            'scenario': BUILT_SCENARIO}
