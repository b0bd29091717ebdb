"""
The suite's nodes by name: the class, the declared parameters, the module ``-m`` runs.

The bootstrap, the params-file generator and the tests take the nodes from here.
"""

from dataclasses import dataclass
import sys

from lqrfl_ros.nodes import (arm_visualizer, fuzzy_supervisor, ik_trajectory, lqr_controller,
                             plant_sim)


@dataclass(frozen=True)
class NodeEntry:
    """One node of the suite."""

    name: str
    node_class: type
    specs: tuple
    module: str

    def command(self, *args):
        """Return the command line that runs this node as a process of its own."""
        return [sys.executable, '-m', self.module, *args]


def _entry(name, module, node_class):
    return NodeEntry(name, node_class, tuple(module.SPECS), module.__name__)


NODES = {entry.name: entry for entry in (
    _entry('plant_sim', plant_sim, plant_sim.PlantSimNode),
    _entry('ik_trajectory', ik_trajectory, ik_trajectory.IkTrajectoryNode),
    _entry('lqr_controller', lqr_controller, lqr_controller.LqrControllerNode),
    _entry('fuzzy_supervisor', fuzzy_supervisor, fuzzy_supervisor.FuzzySupervisorNode),
    _entry('arm_visualizer', arm_visualizer, arm_visualizer.ArmVisualizerNode),
)}
