"""The arm's closed forms against Pinocchio, an independent rigid-body library, on its URDF."""

from lqrfl_ros.core.arm.dynamics import (ArmParams, coriolis_matrix, forward_dynamics,
                                         friction_torques, gravity_torques, mass_matrix)
from lqrfl_ros.core.arm.linear_models import exact_model
from lqrfl_ros.core.arm.model_files import urdf
import numpy as np
import pytest

pin = pytest.importorskip('pinocchio')

ARMS = {'paper arm': ArmParams(),
        'built arm': ArmParams(gravity=9.81, b1=0.05, b2=0.03, ir1=2e-5, ir2=1e-5,
                               gear1=50.0, gear2=30.0, m2=0.41, r1=0.11)}
STATES = 1000
TOL = 1e-12


def _pinocchio(params):
    """Return Pinocchio's model and data of the generated URDF, with gravity and armature."""
    model = pin.buildModelFromXML(urdf(params))
    model.gravity.linear = np.array([0.0, -params.gravity, 0.0])
    model.armature = np.array(params.armature())
    return model, model.createData()


def _symmetric(upper):
    return np.triu(upper) + np.triu(upper, 1).T


@pytest.mark.parametrize('name', ARMS)
def test_the_core_is_pinocchio_at_1000_random_states(name):
    params = ARMS[name]
    model, data = _pinocchio(params)
    # Continuous joints: Pinocchio's configuration is (cos, sin) per joint.
    assert (model.nq, model.nv) == (4, 2)
    rng = np.random.default_rng(5)
    worst = dict.fromkeys(('M', 'C', 'g', 'aba', 'skew', 'A', 'B'), 0.0)
    for _ in range(STATES):
        q, dq = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-4.0, 4.0, 2)
        tau = rng.uniform(-2.0, 2.0, 2)
        config = np.array([np.cos(q[0]), np.sin(q[0]), np.cos(q[1]), np.sin(q[1])])
        m = _symmetric(pin.crba(model, data, config))
        c = pin.computeCoriolisMatrix(model, data, config, dq).copy()
        g = pin.computeGeneralizedGravity(model, data, config)
        # Pinocchio's ABA has no joint friction: the viscous torque is applied as a force.
        applied = tau - friction_torques(params, dq)
        ddq = pin.aba(model, data, config, dq, applied).copy()
        worst['M'] = max(worst['M'], np.max(np.abs(m - mass_matrix(params, q))))
        worst['C'] = max(worst['C'], np.max(np.abs(c - coriolis_matrix(params, q, dq))))
        worst['g'] = max(worst['g'], np.max(np.abs(g - gravity_torques(params, q))))
        worst['aba'] = max(worst['aba'], np.max(np.abs(ddq - forward_dynamics(params, q, dq,
                                                                              tau))))
        # dM/dt - 2 C is skew-symmetric: dM/dt by central differences of crba along dq.
        eps = 1e-6
        plus, minus = q + eps * dq, q - eps * dq
        m_dot = (_symmetric(pin.crba(model, data, np.array(
            [np.cos(plus[0]), np.sin(plus[0]), np.cos(plus[1]), np.sin(plus[1])])))
            - _symmetric(pin.crba(model, data, np.array(
                [np.cos(minus[0]), np.sin(minus[0]), np.cos(minus[1]), np.sin(minus[1])])))
        ) / (2 * eps)
        n = m_dot - 2.0 * c
        worst['skew'] = max(worst['skew'], np.max(np.abs(n + n.T)))
        # The exact linearization about (q, dq, ddq) against ABA's analytic derivatives;
        # the viscous friction enters d(ddq)/d(dq) as -M^-1 B_v.
        pin.computeABADerivatives(model, data, config, dq, applied)
        m_inv = _symmetric(data.Minv)
        a, b = exact_model(params, q, dq, ddq)
        viscous = m_inv @ np.diag([params.b1, params.b2])
        worst['A'] = max(worst['A'], np.max(np.abs(a[2:, :2] - data.ddq_dq)),
                         np.max(np.abs(a[2:, 2:] - (data.ddq_dv - viscous))))
        worst['B'] = max(worst['B'], np.max(np.abs(b[2:] - m_inv)))
    # Closed forms against Pinocchio's recursive algorithms: rounding only. The accelerations
    # and their derivatives divide by det M (about 1e-3 kg^2 m^4 here), which scales the
    # rounding by up to ~1e2: still inside 1e-12 (measured: 1.5e-13 at worst).
    # The skew check runs on a central difference of step 1e-6: its error is ~1e-9.
    tolerances = {'M': TOL, 'C': TOL, 'g': TOL, 'aba': TOL, 'A': TOL, 'B': TOL, 'skew': 1e-8}
    for key, value in worst.items():
        assert value <= tolerances[key], (key, value)
