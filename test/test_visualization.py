"""
The visualization around the suite: in the bootstrap, the recording, the files shipped.

The visualizer joins the suite by default and ``--no-viz`` leaves it out, with the plant's
lockstep subscriber count following; a recording holds the markers for Foxglove; the RViz
and Foxglove files are what the nodes publish; ``lqrfl run --plots`` writes arm.gif.
"""

import json
from pathlib import Path

from lqrfl_ros.cli.main import main
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.nodes.arm_visualizer import _styles
from lqrfl_ros.suite.bootstrap import run_suite, SuiteConfig
from lqrfl_ros.suite.params_files import suite_parameters
from lqrfl_ros.tools.foxglove_layout import LAYOUT_PATH, layout_text, main as layout_main
from lqrfl_ros.tools.recorder import recording, SUITE_TOPICS
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
RATES = Rates(physics=1000.0, control=1000.0, supervisor=100.0)


@pytest.mark.parametrize('controller', ['lqr_paper', 'lqrfl_paper'])
def test_the_plant_waits_for_the_visualizer_only_when_it_runs(controller):
    counts = {}
    for visualizer in (True, False):
        config = SuiteConfig(scenario=get_scenario('table4'), controller=controller,
                             mode='lockstep', visualizer=visualizer)
        params = suite_parameters(config, record=True)
        assert ('arm_visualizer' in params) == visualizer
        counts[visualizer] = params['plant_sim']['lockstep_wait_subscribers']
        # Every node but the plant subscribes joint_states, and so does the recording probe.
        assert counts[visualizer] == len(params) - 1 + 1
    assert counts[True] == counts[False] + 1


def test_the_foxglove_layout_file_is_current_and_names_suite_topics():
    assert LAYOUT_PATH.read_text() == layout_text(), \
        'run python -m lqrfl_ros.tools.foxglove_layout --write'
    layout = json.loads(LAYOUT_PATH.read_text())
    text = json.dumps(layout)
    served = {'/' + topic.lstrip('/') for topic in SUITE_TOPICS}
    for topic in ('/arm_markers', '/joint_states', '/desired_joint_states', '/lqr_weights',
                  '/lqr_gain', '/diagnostics', '/target_point', '/joint_torque_cmd'):
        assert f'"{topic}' in text and topic in served


def test_a_namespaced_layout_names_the_namespaced_topics(tmp_path, capsys):
    out = tmp_path / 'arm_a.json'
    assert layout_main(['--namespace', 'arm_a', '--out', str(out)]) == 0
    assert out.read_text() == layout_text('/arm_a')
    root, namespaced = layout_text(), out.read_text()
    # Every suite topic but the absolute /diagnostics moves into the namespace, and
    # nothing else changes.
    assert namespaced.count('"/arm_a/') == root.count('"/') - root.count('"/diagnostics"')
    assert namespaced.replace('/arm_a/', '/') == root
    assert '"/arm_a/target_point"' in namespaced and '"/diagnostics"' in namespaced
    for argv in (['--namespace', '9lives', '--out', str(out)], ['--namespace', 'arm_a'],
                 ['--namespace', 'arm_a', '--write']):
        with pytest.raises(SystemExit) as stop:
            layout_main(argv)
        assert stop.value.code == 2
    errors = capsys.readouterr().err
    assert 'is not a ROS namespace' in errors and '--namespace goes with --out' in errors


def test_the_rviz_config_shows_the_markers_in_base_link():
    config = yaml.safe_load((REPO / 'config' / 'lqrfl.rviz').read_text())
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'base_link'
    markers = [d for d in manager['Displays'] if d['Class'] == 'rviz_default_plugins/MarkerArray']
    assert len(markers) == 1 and markers[0]['Topic']['Value'] == '/arm_markers'
    drawn = {style.ns for style in _styles(0.01).values()}
    assert set(markers[0]['Namespaces']) == drawn
    publish = [t for t in manager['Tools'] if t['Class'] == 'rviz_default_plugins/PublishPoint']
    assert publish[0]['Topic']['Value'] == '/target_point'


def test_setup_installs_the_viewer_files_and_the_executable():
    # setup.py installs every file under config/ (test_install.py checks an install).
    setup = (REPO / 'setup.py').read_text()
    assert '] + config_files(),' in setup
    for name in ('lqrfl.rviz', 'foxglove_layout.json'):
        assert (REPO / 'config' / name).is_file()
    assert "'arm_visualizer = lqrfl_ros.nodes.arm_visualizer:main'" in setup


def _recorded(path):
    from mcap_ros2.reader import read_ros2_messages
    by_topic = {}
    for message in read_ros2_messages(str(path)):
        by_topic.setdefault(message.channel.topic, []).append(message)
    return by_topic


@pytest.mark.ros
def test_a_recording_holds_the_arm_markers(tmp_path):
    config = SuiteConfig(scenario=get_scenario('table4'), controller='lqr_paper',
                         mode='lockstep', rates=RATES)
    path = tmp_path / 'run.mcap'
    # Long enough in wall time for a few 30 Hz drawings whatever the machine's speed.
    run_suite(config, duration=3.0, recorder=recording(path))
    by_topic = _recorded(path)
    drawings = by_topic['/arm_markers']
    assert drawings
    assert drawings[0].schema.name == 'visualization_msgs/msg/MarkerArray'
    namespaces = {marker.ns for message in drawings for marker in message.ros_msg.markers}
    assert {'arm', 'reference', 'workspace'} <= namespaces
    assert all(marker.header.frame_id == 'base_link'
               for message in drawings for marker in message.ros_msg.markers)
    points = by_topic['/desired_trajectory_point']
    assert points and all(len(m.ros_msg.points) == 1 for m in points)
    assert by_topic['/trajectory_goal']


@pytest.mark.ros
def test_run_no_viz_leaves_the_markers_out(tmp_path):
    config = SuiteConfig(scenario=get_scenario('table4'), controller='lqr_paper',
                         mode='lockstep', rates=RATES, visualizer=False)
    path = tmp_path / 'run.mcap'
    run_suite(config, duration=0.5, recorder=recording(path))
    assert '/arm_markers' not in _recorded(path)


@pytest.mark.ros
def test_run_plots_write_arm_gif(tmp_path):
    from PIL import Image
    out = tmp_path / 'plots'
    assert main(['run', '--controller', 'lqr_paper', '--duration', '1', '--control-rate',
                 '200', '--supervisor-rate', '20', '--no-viz', '--plots', str(out)]) == 0
    gif = out / 'arm.gif'
    assert gif.stat().st_size < 1_000_000
    with Image.open(gif) as image:
        assert image.format == 'GIF' and image.n_frames > 5
