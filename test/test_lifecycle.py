"""
lqr_controller as a managed node, driven through the standard lifecycle services.

The test's client calls ``/lqr_controller/change_state`` and ``get_state`` as
``ros2 lifecycle set`` and ``ros2 lifecycle get`` do, in realtime and in lockstep.
"""

import gc
from pathlib import Path
import random
import time

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.nodes.lqr_controller import LqrControllerNode
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.messages import joint_state
from lqrfl_ros.ros.qos import LATCHED_QOS
from lqrfl_ros.suite.bootstrap import SuiteConfig
from lqrfl_ros.suite.params_files import suite_parameters, write_params_file
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from ros_harness import participants, RosHarness, stamp, TIMEOUT
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.ros


class Lifecycle:
    """A client of one node's lifecycle services."""

    def __init__(self, ros, node_name='lqr_controller'):
        self.ros = ros
        self._change = ros.probe.create_client(ChangeState, f'/{node_name}/change_state')
        self._get = ros.probe.create_client(GetState, f'/{node_name}/get_state')
        assert ros.spin_until(lambda: self._change.service_is_ready()
                              and self._get.service_is_ready())

    def _call(self, client, request):
        future = client.call_async(request)
        assert self.ros.spin_until(future.done, TIMEOUT)
        return future.result()

    def change(self, transition):
        """Request ``transition`` (a Transition id); return whether it succeeded."""
        return self._call(self._change, ChangeState.Request(
            transition=Transition(id=transition))).success

    def state(self):
        """Return the node's current state label."""
        return self._call(self._get, GetState.Request()).current_state.label


def send_state(publisher, t, q=(0.1, 0.2)):
    publisher.publish(joint_state(stamp(t), list(q), [0.0, 0.0]))


# The lifecycle is the node's whatever controller it hosts: the LQR design and a baseline.
@pytest.mark.parametrize('controller', ['', 'pd'])
def test_controller_goes_through_its_lifecycle_by_the_standard_services(ros, controller):
    node = ros.add(LqrControllerNode(parameter_overrides=[
        Parameter('autostart', value=False), Parameter('state_timeout', value=60.0),
        Parameter('controller', value=controller)]))
    lifecycle = Lifecycle(ros)
    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    torques = ros.inbox(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    gains = ros.inbox(Float64MultiArray, topics.LQR_GAIN, LATCHED_QOS)
    assert lifecycle.state() == 'unconfigured'
    assert node.health.values['lifecycle_state'] == 'unconfigured'
    # Unconfigured: nothing subscribes the states, nothing answers.
    assert node.count_subscribers(topics.JOINT_STATES) == 0
    assert not lifecycle.change(Transition.TRANSITION_ACTIVATE)  # not from unconfigured

    assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
    assert lifecycle.state() == 'inactive'
    assert ros.spin_until(lambda: len(gains) >= 1)  # K designed
    assert ros.wait_matched(states, references)
    references.publish(joint_state(stamp(0.0), [0.5, 0.5], [0.0, 0.0]))
    send_state(states, 0.001)
    ros.spin_for(0.3)
    assert len(torques) == 0  # inactive: no answer

    assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
    assert lifecycle.state() == 'active'
    assert ros.wait_matched(torques.subscription)
    references.publish(joint_state(stamp(0.0), [0.5, 0.5], [0.0, 0.0]))
    t = [0.002]

    def answered():
        t[0] += 0.001
        send_state(states, t[0])
        ros.spin_for(0.02)
        return any(msg.data[0] != 0.0 for msg in torques)
    assert ros.spin_until(answered)

    count = len(torques)
    assert lifecycle.change(Transition.TRANSITION_DEACTIVATE)
    assert lifecycle.state() == 'inactive'
    assert ros.spin_until(lambda: len(torques) == count + 1)
    assert list(torques.latest.data) == [0.0, 0.0]  # one zero-torque command
    for _ in range(20):
        t[0] += 0.001
        send_state(states, t[0])
    ros.spin_for(0.5)
    assert len(torques) == count + 1  # and nothing after it

    assert lifecycle.change(Transition.TRANSITION_CLEANUP)
    assert lifecycle.state() == 'unconfigured'
    assert node.count_subscribers(topics.JOINT_STATES) == 0
    assert node.count_publishers(topics.JOINT_TORQUE_CMD) == 0

    assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
    assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
    assert lifecycle.change(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert lifecycle.state() == 'finalized'
    assert node.count_subscribers(topics.JOINT_STATES) == 0


def test_invalid_parameters_fail_configure_with_the_reason(ros):
    # Read only at configure (autostart false): a model that does not exist.
    node = ros.add(LqrControllerNode(parameter_overrides=[
        Parameter('autostart', value=False), Parameter('model', value='nonsense')]))
    lifecycle = Lifecycle(ros)
    assert not lifecycle.change(Transition.TRANSITION_CONFIGURE)
    assert lifecycle.state() == 'unconfigured'
    assert "model must be one of ('paper', 'exact')" in str(node._configure_error)
    assert node.set_parameters([Parameter('model', value='exact')])[0].successful
    assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
    assert lifecycle.state() == 'inactive'


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_transitions_in_quick_succession_leave_the_node_alive(ros, mode):
    # configure then cleanup back to back, and whole cycles, 0-30 ms apart. Half of the
    # pauses do not spin, so the timers that configure made expire meanwhile and their
    # calls are queued when cleanup destroys them; the others spin through them.
    node = ros.add(LqrControllerNode(parameter_overrides=[
        Parameter('autostart', value=False), Parameter('mode', value=mode),
        Parameter('use_sim_time', value=mode == 'lockstep')]))
    lifecycle = Lifecycle(ros)
    success = TransitionCallbackReturn.SUCCESS
    pauses = random.Random(26)

    def pause():
        seconds = pauses.uniform(0.0, 0.03)
        if pauses.random() < 0.5:
            time.sleep(seconds)
        else:
            ros.spin_for(seconds)
    for cycle in range(40):
        assert node.trigger_configure() == success
        pause()
        if cycle % 2:
            assert node.trigger_activate() == success
            pause()
            assert node.trigger_deactivate() == success
            pause()
        assert node.trigger_cleanup() == success
        pause()
    ros.spin_for(0.5)  # every call queued before the last cleanup has come by now
    assert lifecycle.state() == 'unconfigured'
    assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
    assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
    assert node.health.values['lifecycle_state'] == 'active'


def test_autostart_is_active_at_once(ros):
    node = ros.add(LqrControllerNode())
    assert Lifecycle(ros).state() == 'active'
    assert node.health.values['lifecycle_state'] == 'active'


def test_lockstep_holds_the_plant_while_the_controller_is_inactive(ros, tmp_path):
    # Lockstep waits for every answer: with the controller inactive the plant re-sends
    # its state and its simulated time stands still; activated, the loop goes on.
    rates = Rates(physics=1000.0, control=200.0, supervisor=20.0)
    config = SuiteConfig(scenario=get_scenario('table4'), controller='lqr_paper',
                         mode='lockstep', rates=rates, inactive=True)
    parameters = suite_parameters(config)
    path = write_params_file(parameters, Path(tmp_path) / 'params.yaml')
    args = ['--ros-args', '--params-file', str(path)]
    nodes = {name: ros.add(NODES[name].node_class(cli_args=args)) for name in parameters}
    plant = nodes['plant_sim']
    lifecycle = Lifecycle(ros)
    assert lifecycle.state() == 'unconfigured'
    ros.spin_for(1.0)
    assert plant.sim_time == 0.0
    assert lifecycle.change(Transition.TRANSITION_CONFIGURE)
    ros.spin_for(0.5)
    assert plant.sim_time == 0.0  # configured but inactive: still no answer
    assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
    assert ros.spin_until(lambda: plant.sim_time > 0.5)
    assert lifecycle.change(Transition.TRANSITION_DEACTIVATE)
    ros.spin_for(0.2)
    held = plant.sim_time
    ros.spin_for(1.0)
    assert plant.sim_time == held
    assert lifecycle.change(Transition.TRANSITION_ACTIVATE)
    assert ros.spin_until(lambda: plant.sim_time > held + 0.5)


def test_a_destroyed_controller_takes_its_dds_participant_with_it():
    # With the garbage collector off, nothing but destroy_node can end the participant: a
    # state machine left alive keeps it until a collection, at a moment nobody chose.
    before = participants()
    gc.disable()
    try:
        harness = RosHarness()
        harness.add(LqrControllerNode())
        harness.spin_for(0.2)
        assert len(participants()) == len(before) + 1
        harness.close()
        assert participants() == before
    finally:
        gc.enable()


def test_activation_clears_an_lqis_integrators(ros):
    # The integrators of a run that was deactivated do not carry over into the next; a
    # cleanup and configure builds the controller anew.
    from lqrfl_ros.core.arm.dynamics import ArmParams
    from lqrfl_ros.core.control.registry import make_controller
    import numpy as np
    node = ros.add(LqrControllerNode(parameter_overrides=[
        Parameter('autostart', value=False), Parameter('controller', value='lqi_paper')]))
    success = TransitionCallbackReturn.SUCCESS
    assert node.trigger_configure() == success and node.trigger_activate() == success
    x, zero = np.array([0.1, 0.2, 0.0, 0.0]), np.zeros(2)
    fresh = make_controller('lqi_paper', ArmParams())[0].torque(5.0, x, zero, zero, zero)
    controller = node._controller
    for t in (4.0, 4.5):
        wound = controller.torque(t, x, zero, zero, zero)
    assert np.all(np.abs(wound - fresh) > 1e-3)
    assert node.trigger_deactivate() == success and node.trigger_activate() == success
    assert node._controller is controller
    np.testing.assert_array_equal(controller.torque(5.0, x, zero, zero, zero), fresh)
