"""
fuzzy_supervisor: the Mamdani tuner of Q and R (paper Section 3.2, Table 1).

Subscribes ``joint_states`` and ``desired_joint_states``; at ``rate`` evaluates the tuner
on ``(e, de) = (q_ref - q, dq_ref - dq)`` and publishes ``lqr_weights``
(Float64MultiArray ``[q1, q2, q3, q4, r]``, transient-local so a late controller gets the
latest). In lockstep it evaluates on the states whose stamps fall on its period, and
reads only those. The joints are those of ``joint_names``.

A new ``rule_base`` is read and checked in the parameter callback, which refuses a bad
one with the reason; its inference tables are built in a worker process
(``core/background.py``), and the tuner in force stays until they are ready: the next tick
takes them (realtime), or the next evaluation waits for them (lockstep, so which
evaluation first uses them does not depend on the build's speed). Until then
``ros2 param get`` gives the new file and the ``rule_base`` value on ``/diagnostics`` the
one in force. A build that fails logs one line and keeps the tuner in force.
"""

from lqrfl_ros.core.background import BackgroundBuild, worker_pool
from lqrfl_ros.core.fuzzy.inference import FuzzyTuner
from lqrfl_ros.core.fuzzy.rule_base import load_rule_base, paper_rule_base
from lqrfl_ros.core.fuzzy.tables import inference_tables
from lqrfl_ros.core.reference.stamped import StampedReferences
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.arm_parameters import joint_names_spec
from lqrfl_ros.ros.cdr import header_stamp_ns, read_serialized_joint_state, weights_cdr
from lqrfl_ros.ros.diagnostics import ERROR, Health, OK, WARN
from lqrfl_ros.ros.messages import check_joint_names, InvalidMessage
from lqrfl_ros.ros.modes import check_mode, period_ns
from lqrfl_ros.ros.parameters import declare, ParameterSpec
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.ros.schedule import check_phase, HEALTH_PHASES, PhasedTimer, SUPERVISOR_PHASE
from lqrfl_ros.ros.spin import node_main
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

SPECS = [
    ParameterSpec('mode', 'realtime', "'realtime' (timer) or 'lockstep' (evaluate on the states "
                  'stamped at multiples of the period)', read_only=True),
    ParameterSpec('rate', 100.0, 'evaluation rate (Hz)', lo=0.01, hi=10000.0, read_only=True),
    ParameterSpec('tick_phase', SUPERVISOR_PHASE, 'realtime: offset (s) of the evaluations from '
                  'whole multiples of the period on the system clock (see doc/timing.md)',
                  lo=0.0, hi=100.0, read_only=True),
    ParameterSpec('rule_base', '', "rule-base YAML file; '' = the package's config/fuzzy.yaml "
                  '(the paper); a new one is in force once its tables are built'),
    joint_names_spec(),
]


class FuzzySupervisorNode(Node):
    """The fuzzy supervisor node."""

    def __init__(self, **kwargs):
        super().__init__('fuzzy_supervisor', **kwargs)
        self.health = Health(self, HEALTH_PHASES['fuzzy_supervisor'])
        self._tuner = None
        self._builds = BackgroundBuild(worker_pool)
        declare(self, SPECS, self._apply)
        # Before the loop runs: spawning the worker takes tens of ms (core/background.py).
        self._builds.start('lqrfl_ros.core.fuzzy.tables')
        self._pub = self.create_publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
        self._lockstep = self._config['mode'] == 'lockstep'
        self._period_ns = period_ns(self._config['rate'])
        # Serialized: a JointState costs more to build than the fuzzy step, and in lockstep
        # only the messages stamped on a tick are read at all.
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, STREAM_QOS,
                                 raw=True)
        self.create_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_reference,
                                 STREAM_QOS, raw=True)
        self._state = None
        self._reference = None
        self._references = StampedReferences()
        self.updates_published = 0
        if not self._lockstep:
            PhasedTimer(self, 1.0 / self._config['rate'], self._tick, self._config['tick_phase'])
        self.health.report(WARN, 'waiting for joint states and a reference')

    def _apply(self, values):
        check_mode(values['mode'])
        check_phase(values['tick_phase'], 1.0 / values['rate'])
        path = values['rule_base']
        rule_base = load_rule_base(path) if path else paper_rule_base()
        joint_names = check_joint_names(values['joint_names'])
        self._config, self._joint_names = dict(values), joint_names
        if self._tuner is None:
            # Start-up: nothing runs yet, and the node starts with its rule base in force.
            self._use_tuner(path, FuzzyTuner(rule_base))
        else:
            # The worker builds the tables only: it never loads the compiled inference.
            self._builds.submit(inference_tables, rule_base, tag=(path, rule_base))

    def _use_tuner(self, path, tuner):
        self._tuner = tuner
        self.health.values['rule_base'] = path or 'config/fuzzy.yaml'

    def _take_tuner(self, built):
        """Put the tuner of a finished build in force, or log why it failed."""
        if built is None:
            return
        path, rule_base = built.tag
        if built.error is not None:
            self.health.count('rule_base_build_failed')
            self.health.log(ERROR, 'rule_base', f'rule base {path!r} failed to build '
                                                f'({built.error!r}): keeping '
                                                f'{self.health.values["rule_base"]}')
            return
        self._use_tuner(path, FuzzyTuner(rule_base, built.value))
        self.health.log(OK, 'rule_base', f'rule base {self.health.values["rule_base"]} in '
                                         'force')

    def destroy_node(self):
        """Destroy the node and end the worker process of the rule-base builds."""
        self._builds.close()
        super().destroy_node()

    def _read(self, data, kind):
        if self._lockstep:
            stamp = header_stamp_ns(data)
            if stamp is None or stamp % self._period_ns:
                return None
        try:
            return read_serialized_joint_state(data, self._joint_names)
        except InvalidMessage as exc:
            self.health.refuse(kind, str(exc))
            return None

    def _on_state(self, msg):
        state = self._read(msg, 'joint_state')
        if state is not None:
            self._state = state
            if self._lockstep:
                self._evaluate_lockstep()

    def _on_reference(self, msg):
        reference = self._read(msg, 'reference')
        if reference is None:
            return
        if self._lockstep:
            self._references.put(*reference)
            self._evaluate_lockstep()
        else:
            self._reference = reference

    def _evaluate_lockstep(self):
        if self._state is None:
            return
        stamp, state = self._state
        reference = None if stamp % self._period_ns else self._references.due(stamp)
        if reference is None:
            return
        self._references.answered(stamp)
        self._take_tuner(self._builds.wait())
        self._evaluate(state, reference)

    def _tick(self):
        self._take_tuner(self._builds.take())
        if self._state is not None and self._reference is not None:
            self._evaluate(self._state[1], self._reference[1])

    def _evaluate(self, state, reference):
        (q, dq), (q_ref, dq_ref) = state, reference
        try:
            q_diag, r = self._tuner.weights_for_state(np.concatenate([q, dq]), q_ref, dq_ref)
        except ValueError as exc:
            self.health.refuse('evaluation', str(exc))
            return
        self._pub.publish(weights_cdr(q_diag.tolist(), r))
        self.updates_published += 1
        self.health.values['q_diag'] = [round(float(v), 4) for v in q_diag]
        self.health.values['r'] = round(r, 4)
        if self.health.level != OK:
            self.health.report(OK, 'publishing weights')


def main(argv=None):
    """Run fuzzy_supervisor (``ros2 run lqrfl_ros fuzzy_supervisor``)."""
    return node_main(FuzzySupervisorNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
