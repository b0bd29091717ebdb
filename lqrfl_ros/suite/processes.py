"""
The suite's nodes as OS processes: start them, notice one that ends, stop them all.

Each node runs ``python -m <its module>`` with the same ROS arguments (the generated params
file). The plant and the controller, the two nodes between a state going out and its
torque coming back, get the real-time options.
"""

import os
import signal
import subprocess
import sys
import time

from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros.spin import PARENT_PID_ENV

# The nodes between a state going out and its torque coming back.
CRITICAL_NODES = ('plant_sim', 'lqr_controller')
PROCESS_STOP_TIMEOUT = 10.0


def node_command(name, config, ros_args):
    """Return the command line of node ``name`` under ``config`` (a SuiteConfig)."""
    options = []
    if name in CRITICAL_NODES:
        if config.rt_priority:
            options += ['--rt-priority', str(config.rt_priority)]
        if config.pin_cpus:
            cpus = sorted(os.sched_getaffinity(0))
            options += ['--cpus', str(cpus[CRITICAL_NODES.index(name)])]
    return NODES[name].command(*options, *ros_args)


class NodeProcesses:
    """The node processes of one run, by node name."""

    def __init__(self):
        """Start with no process."""
        self.children = {}

    def start(self, names, config, ros_args, pass_fds=()):
        """
        Start one process per node of ``names``, each to die with this process.

        ``PARENT_PID_ENV`` tells a node whose death it must not outlive (see
        ``ros/spin.py``), so that even a ``kill -9`` of this process leaves no orphan.
        """
        env = {**os.environ, PARENT_PID_ENV: str(os.getpid())}
        for name in names:
            self.children[name] = subprocess.Popen(node_command(name, config, ros_args),
                                                   env=env, pass_fds=pass_fds)

    def exited(self):
        """Return ``[(name, exit code)]`` of the processes that have ended."""
        return [(name, child.poll()) for name, child in self.children.items()
                if child.poll() is not None]

    def stop(self):
        """SIGINT every process, wait up to :data:`PROCESS_STOP_TIMEOUT` (then kill), reap."""
        for child in self.children.values():
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        deadline = time.monotonic() + PROCESS_STOP_TIMEOUT
        for name, child in self.children.items():
            try:
                child.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                print(f'lqrfl: {name} did not stop within {PROCESS_STOP_TIMEOUT} s of SIGINT; '
                      'killed it', file=sys.stderr)
                child.kill()
                child.wait()
