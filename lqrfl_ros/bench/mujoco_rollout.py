"""
MuJoCo's open-loop rollout of the arm beside the batched closed loop, on the same arm.

MuJoCo's ``rollout`` module steps many copies of a model from their initial states under
given controls, in C, on one thread here (one MjData). The arm is the MJCF of
``model_files.mjcf`` with the built terms on (gravity, viscous friction, armature: the
ones MuJoCo computes itself), stepped by MuJoCo's RK4 at 1 kHz under random torques. The
batched closed loop runs the same arm (Coulomb friction too) with LQR-FL closing the loop
in one process. A rollout-step is one physics step of one rollout in both.
"""

import time

from lqrfl_ros.bench.batch import batch_run
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.model_files import mjcf
import numpy as np

# A vertical arm with the friction and motors of a small geared arm of this size: the
# values of double_pendulum's identified design C.0 (dfki-ric-underactuated-lab).
BUILT_TERMS = {'gravity': 9.81, 'b1': 0.011, 'b2': 0.0044, 'fc1': 0.093, 'fc2': 0.077,
               'fc_speed': 0.01, 'ir1': 6.3e-5, 'ir2': 6.3e-5, 'gear1': 6.0, 'gear2': 6.0}
DT = 0.001


def mujoco_rollout_steps_per_s(count=1000, duration=1.0, seed=0):
    """Return MuJoCo's rollout-steps per second for ``count`` rollouts of ``duration`` s."""
    import mujoco
    from mujoco import rollout
    model = mujoco.MjModel.from_xml_string(mjcf(ArmParams(**BUILT_TERMS), DT))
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
    wall, steps = batch_run(count, duration, arm=BUILT_TERMS)
    batched = steps / wall
    mujoco_rate = mujoco_rollout_steps_per_s(count, duration)
    return {'mujoco_rollout_steps_per_s': mujoco_rate, 'batch_built_steps_per_s': batched,
            'batch_vs_mujoco': batched / mujoco_rate, 'count': count, 'duration_s': duration,
            'arm': BUILT_TERMS}
