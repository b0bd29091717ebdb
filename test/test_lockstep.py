"""
The lockstep suite against what stops its simulated time: bad stamps, an inactive controller.

The suite's nodes run in the test's executor from the params file ``lqrfl run`` would
give them.
"""

from pathlib import Path
import re

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.messages import joint_state
from lqrfl_ros.suite.bootstrap import SuiteConfig
from lqrfl_ros.suite.params_files import suite_parameters, write_params_file
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from ros_harness import TIMEOUT
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros

RATES = Rates(physics=1000.0, control=200.0, supervisor=20.0)


def lockstep_suite(ros, tmp_path, **config):
    """Start the lockstep suite's nodes in the harness; return them by name."""
    parameters = suite_parameters(SuiteConfig(scenario=get_scenario('table4'), mode='lockstep',
                                              rates=RATES, **config))
    path = write_params_file(parameters, Path(tmp_path) / 'params.yaml')
    args = ['--ros-args', '--params-file', str(path)]
    return {name: ros.add(NODES[name].node_class(cli_args=args)) for name in parameters}


def test_states_stamped_at_the_end_of_time_neither_kill_nor_lock_the_loop(ros, tmp_path):
    nodes = lockstep_suite(ros, tmp_path, controller='lqrfl_paper')
    plant, controller = nodes['plant_sim'], nodes['lqr_controller']
    assert ros.spin_until(lambda: plant.sim_time > 0.2)
    states = ros.publisher(JointState, topics.JOINT_STATES)
    assert ros.wait_matched(states)
    last = 2 ** 31 - 1  # the largest sec; the nanoseconds of a Time are below 1e9
    bogus = [Time(sec=last, nanosec=2 ** 32 - 1)] + [
        Time(sec=last - 2 + k, nanosec=999_999_999) for k in range(3)]
    for time in bogus:
        states.publish(joint_state(time, [0.0, 0.0], [0.0, 0.0]))
    assert ros.spin_until(lambda: 'refused_joint_state' in controller.health.counters)
    held = plant.sim_time
    # Refused for state_timeout at most (in practice one re-send period of the plant), then
    # stamps are ordered afresh and the loop goes on: a second of simulated time.
    assert ros.spin_until(lambda: plant.sim_time > held + 1.0, 2 * TIMEOUT), (
        plant.sim_time, controller.health.counters)
    assert controller.health.counters['stamps_reordered'] >= 1
    assert controller.health.level == DiagnosticStatus.OK


def test_every_node_keeps_reporting_while_simulated_time_stands_still(ros, tmp_path):
    # --inactive: the controller answers no state, the plant re-sends its first one and
    # the simulated time stays at 0. Diagnostics run on the system clock, and say why.
    nodes = lockstep_suite(ros, tmp_path, controller='lqrfl_paper', inactive=True,
                           visualizer=False)
    diagnostics = ros.inbox(DiagnosticArray, topics.DIAGNOSTICS)
    names = {f'/{name}' for name in nodes}

    def latest():
        return {status.name: status for msg in diagnostics for status in msg.status}

    def reported_twice():
        counts = {}
        for msg in diagnostics:
            for status in msg.status:
                counts[status.name] = counts.get(status.name, 0) + 1
        return all(counts.get(name, 0) >= 2 for name in names)
    assert ros.spin_until(reported_twice, 2 * TIMEOUT), sorted(latest())
    assert nodes['plant_sim'].sim_time == 0.0
    # Unconfigured, the controller does not subscribe the states: the first one waits (for
    # as long as discovery takes, fewer of the others are matched).
    waiting = (r'waiting: the first state waits for 3 subscribers of joint_states, 2 matched '
               r'after \d+\.\d s \(is lqr_controller active\?\); simulated time stands still')
    assert ros.spin_until(lambda: re.fullmatch(waiting, latest()['/plant_sim'].message)), (
        latest()['/plant_sim'].message)
    assert latest()['/plant_sim'].level == DiagnosticStatus.WARN
    controller = latest()['/lqr_controller']
    assert (controller.level, controller.message) == (
        DiagnosticStatus.WARN, 'unconfigured: not answering joint states')
    # Active, the loop runs and the plant is OK; deactivated, its state waits unanswered.
    node = nodes['lqr_controller']
    assert node.trigger_configure() == node.trigger_activate() == TransitionCallbackReturn.SUCCESS
    assert ros.spin_until(lambda: nodes['plant_sim'].sim_time > 0.3)
    assert ros.spin_until(lambda: latest()['/plant_sim'].level == DiagnosticStatus.OK)
    assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    assert ros.spin_until(lambda: latest()['/plant_sim'].level == DiagnosticStatus.WARN)
    assert re.fullmatch(r'waiting: no torque command for the state at sim time \d+\.\d{3} s for '
                        r'\d+\.\d s \(is lqr_controller active\?\); simulated time stands still',
                        latest()['/plant_sim'].message), latest()['/plant_sim'].message
