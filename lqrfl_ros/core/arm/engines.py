"""
The physics engines that step the arm: the project's own RK4 and MuJoCo's.

Both give ``step(x, tau) -> x_next`` for one physics period ``dt`` under a torque held
over it, on the state ``x = [q1, q2, dq1, dq2]`` as plain floats (and, for N arms at once,
:func:`make_engine_batch_stepper`):

* ``builtin``: :func:`~lqrfl_ros.core.arm.dynamics.make_stepper`, classical RK4 on the
  closed forms of ``dynamics.py``;
* ``mujoco``: ``mj_step`` with MuJoCo's RK4 on an MJCF model (by default the one
  :func:`~lqrfl_ros.core.arm.model_files.mjcf` writes from the same parameters). MuJoCo
  computes the rigid body, gravity, the joints' damping and armature; the smooth Coulomb
  law is the project's and is applied as a generalized force (``qfrc_applied``) evaluated
  at the start of each step and held over it, where the builtin engine evaluates it at
  every RK4 stage. Both engines implement the same model; they agree to rounding without
  Coulomb friction, and within the error of that zero-order hold with it
  (``test_engines.py`` states the bound).

A non-finite state or torque gives a NaN state, as the builtin engine's arithmetic does,
and a state MuJoCo finds too large (``mjMAXVAL``) steps on: MuJoCo's own reset of the arm
to its zero pose is disabled, so a diverging arm is seen to diverge.

A model file of one's own must have hinge joints ``joint1``, ``joint2`` (one degree of
freedom each, nothing else) and a motor on each; its masses and inertias are then the
file's, not the parameters' (the parameters still give the Coulomb friction).
"""

import math
import os
import stat

from lqrfl_ros.core.arm.dynamics import ArmParams, make_batch_stepper, make_stepper
from lqrfl_ros.core.arm.model_files import JOINTS, mjcf, ModelFileError
from lqrfl_ros.core.validation import as_positive
import numpy as np

#: The engine names, in the order the parameters list them.
ENGINES = ('builtin', 'mujoco')
# Refused before MuJoCo parses it: no arm's model file is this large (bytes).
MAX_MODEL_FILE_BYTES = 1 << 20


class EngineError(ValueError):
    """An engine or model file that cannot step the arm; the message says what to fix."""


def check_engine(name):
    """Return ``name`` if it is an engine of :data:`ENGINES`, else raise EngineError."""
    if name not in ENGINES:
        raise EngineError(f'engine must be one of {ENGINES}, got {name!r}')
    return name


def read_model_file(path):
    """
    Return the text of the model file ``path``, a regular file of bounded size.

    A FIFO or a device is refused before it is opened (it could block or never end), and a
    file over :data:`MAX_MODEL_FILE_BYTES` before it is read.

    :raises ModelFileError: naming the file and what is wrong with it.
    """
    try:
        info = os.stat(path)
    except OSError as exc:
        raise ModelFileError(f'model file {path}: cannot read it: {exc.strerror}') from None
    if not stat.S_ISREG(info.st_mode):
        raise ModelFileError(f'model file {path}: not a regular file; give an MJCF file')
    if info.st_size > MAX_MODEL_FILE_BYTES:
        raise ModelFileError(f'model file {path}: {info.st_size} bytes, over '
                             f'{MAX_MODEL_FILE_BYTES}: an arm model is a few kilobytes')
    try:
        with open(path, 'rb') as stream:
            return stream.read(MAX_MODEL_FILE_BYTES + 1).decode('utf-8')
    except OSError as exc:
        raise ModelFileError(f'model file {path}: cannot read it: {exc.strerror}') from None
    except UnicodeDecodeError:
        raise ModelFileError(f'model file {path}: not UTF-8 text; give an MJCF file') from None


def load_mujoco_model(text):
    """
    Return the MuJoCo model of MJCF ``text``, checked to be a two-joint arm with two motors.

    :returns: ``(model, actuators)``: the MjModel, and the actuator index of each joint.
    :raises ModelFileError: the text does not parse, or the joints or motors are not there.
    """
    import mujoco
    if len(text.encode()) > MAX_MODEL_FILE_BYTES:
        raise ModelFileError(f'the model file has over {MAX_MODEL_FILE_BYTES} bytes: an arm '
                             'model is a few kilobytes')
    try:
        model = mujoco.MjModel.from_xml_string(text)
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else 'parse error'
        raise ModelFileError(f'the model file does not load in MuJoCo: {first}') from None
    if model.nq != 2 or model.nv != 2:
        raise ModelFileError(f'the model must have exactly two hinge joints {JOINTS} and '
                             f'nothing else that moves; it has {model.nq} position and '
                             f'{model.nv} velocity coordinates')
    for index, joint in enumerate(JOINTS):
        found = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
        if found != index or model.jnt_type[index] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ModelFileError(f'the model needs hinge joint {joint!r} as joint {index} '
                                 '(joint1 first): rename or reorder its joints')
    actuators = []
    for joint in range(2):
        on_joint = [a for a in range(model.nu)
                    if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                    and model.actuator_trnid[a, 0] == joint]
        if not on_joint:
            raise ModelFileError(f'the model needs a motor on {JOINTS[joint]!r} (an '
                                 '<actuator><motor joint="..."/>)')
        actuators.append(on_joint[0])
    return model, tuple(actuators)


def make_mujoco_stepper(params, dt, model_text=None):
    """
    Return ``step(x, tau) -> x_next`` stepping MuJoCo at ``dt`` with its RK4 integrator.

    :param model_text: an MJCF text (None: :func:`mjcf` of ``params``); its timestep and
        integrator are set to ``dt`` and RK4.
    """
    import mujoco
    dt = as_positive(dt, 'dt')
    model, actuators = load_mujoco_model(model_text if model_text is not None
                                         else mjcf(params, dt))
    model.opt.timestep = dt
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    # A bad state stays bad (NaN out) instead of MuJoCo resetting the arm to its zero pose.
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    gears = [float(model.actuator_gear[a, 0]) for a in actuators]
    if any(gear == 0.0 for gear in gears):
        raise ModelFileError('a motor of the model has gear 0: it cannot move its joint')
    data = mujoco.MjData(model)
    coulomb = [(params.fc1, params.fc_speed), (params.fc2, params.fc_speed)]
    has_coulomb = params.fc1 > 0.0 or params.fc2 > 0.0

    def step(x, tau):
        if not all(map(math.isfinite, (*x, *tau))):
            # MuJoCo would reset such a state or zero such a control, warn (and write
            # MUJOCO_LOG.TXT) and step on; the builtin RK4 gives NaN.
            return [math.nan] * 4
        data.qpos[0], data.qpos[1], data.qvel[0], data.qvel[1] = x
        data.ctrl[actuators[0]] = tau[0] / gears[0]
        data.ctrl[actuators[1]] = tau[1] / gears[1]
        if has_coulomb:
            for i, (fc, speed) in enumerate(coulomb):
                data.qfrc_applied[i] = -fc * math.tanh(x[2 + i] / speed)
        mujoco.mj_step(model, data)
        return [float(data.qpos[0]), float(data.qpos[1]), float(data.qvel[0]),
                float(data.qvel[1])]
    return step


def make_engine_batch_stepper(engine, params, dt):
    """
    Return the ``step(x, tau)`` of engine ``engine`` for a batch of arms, one per ``params``.

    The arguments and the result are :func:`~lqrfl_ros.core.arm.dynamics.make_batch_stepper`'s
    (the 4 state components and the 2 torques, each an array of one value per arm; ``tau``
    may also be one torque pair for all). ``builtin`` is that stepper; ``mujoco`` has one
    MuJoCo model and data per arm, each stepped in turn by :func:`make_mujoco_stepper`.
    """
    if check_engine(engine) == 'builtin':
        return make_batch_stepper(params, dt)
    steppers = [make_engine_stepper(engine, arm, dt) for arm in params]
    count = len(steppers)

    def step(x, tau):
        states = np.asarray(x, dtype=float).T.tolist()
        torques = np.broadcast_to(np.asarray(tau, dtype=float).reshape(2, -1),
                                  (2, count)).T.tolist()
        return list(np.array([one(state, torque) for one, state, torque in
                              zip(steppers, states, torques)]).T)
    return step


def make_engine_stepper(engine, params, dt, model_text=None):
    """Return the ``step(x, tau)`` of engine ``engine`` (:data:`ENGINES`) for ``params``."""
    if not isinstance(params, ArmParams):
        raise TypeError(f'params must be ArmParams, got {type(params).__name__}')
    if check_engine(engine) == 'builtin':
        if model_text is not None:
            raise EngineError('a model file needs engine mujoco; the builtin engine takes '
                              'the arm parameters')
        return make_stepper(params, dt)
    return make_mujoco_stepper(params, dt, model_text)
