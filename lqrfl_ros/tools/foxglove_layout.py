"""
The Foxglove layout of the suite (``config/foxglove_layout.json``), built with foxglove-sdk.

A 3D panel of ``/arm_markers`` looking down on the arm plane of ``base_link``, whose
publish tool sends a clicked point to ``/target_point``; plots of the joint angles against
the reference, the torques, the LQR weights and the gain's first row; the diagnostics.
The file is generated from :func:`suite_layout` (``python -m lqrfl_ros.tools.foxglove_layout
--write``), and a test checks that it is current.
"""

import argparse
import json
from pathlib import Path
import sys

import foxglove.layouts as fl

LAYOUT_PATH = Path(__file__).resolve().parents[2] / 'config' / 'foxglove_layout.json'
FRAME = 'base_link'


def _plot(title, series, y_label):
    """Return a plot of ``series`` = [(message path, label)] against the receive time."""
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label, timestamp_method='receiveTime')
               for path, label in series],
        show_legend=True, y_axis_label=y_label))


def suite_layout():
    """Return the suite's layout."""
    scene = fl.ThreeDeePanel(title='arm', config=fl.ThreeDeeConfig(
        follow_tf=FRAME,
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=1.5, phi=0.0,
                                            theta_offset=0.0, target_offset=(0.0, 0.2, 0.0)),
        topics={'/arm_markers': fl.BaseRendererRosMarkerTopicSettings(visible=True)},
        layers={'grid': fl.BaseRendererGridLayerSettings(frame_id=FRAME, size=1.0,
                                                         divisions=10)},
        publish=fl.ThreeDeePublishSettings(type='point', point_topic='/target_point')))
    joints = _plot('joint angles', [
        ('/joint_states.position[0]', 'q1'), ('/desired_joint_states.position[0]', 'q1 ref'),
        ('/joint_states.position[1]', 'q2'), ('/desired_joint_states.position[1]', 'q2 ref')],
        'rad')
    torques = _plot('torques', [('/joint_torque_cmd.data[0]', 'tau1'),
                                ('/joint_torque_cmd.data[1]', 'tau2')], 'N m')
    weights = _plot('LQR weights', [(f'/lqr_weights.data[{k}]', label) for k, label in
                                    enumerate(('q1', 'q2', 'q3', 'q4', 'r'))], '')
    gain = _plot('gain, joint 1 row', [(f'/lqr_gain.data[{k}]', label) for k, label in
                                       enumerate(('K11', 'K12', 'K13', 'K14'))], '')
    diagnostics = fl.DiagnosticsSummaryPanel(
        title='diagnostics',
        config=fl.DiagnosticsSummaryConfig(topic_to_render='/diagnostics', sort_by_level=True))

    def column(*panels):
        return fl.SplitContainer(direction='column', items=[
            fl.SplitItem(proportion=1, content=panel) for panel in panels])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=2, content=column(scene, diagnostics)),
        fl.SplitItem(proportion=2, content=column(joints, torques)),
        fl.SplitItem(proportion=1, content=column(weights, gain))]))


def layout_text():
    """Return the layout as the file holds it: indented JSON and a final newline."""
    return json.dumps(json.loads(suite_layout().to_json()), indent=2) + '\n'


def main(argv=None):
    """Write (``--write``) or check (``--check``, exit 1 if stale) the layout file."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    action = parser.add_mutually_exclusive_group(required=True)
    action.add_argument('--write', action='store_true', help='write the layout file')
    action.add_argument('--check', action='store_true', help='exit 1 if the file is stale')
    args = parser.parse_args(argv)
    if args.write:
        LAYOUT_PATH.write_text(layout_text())
        print(f'wrote {LAYOUT_PATH}')
        return 0
    if LAYOUT_PATH.read_text() != layout_text():
        print(f'{LAYOUT_PATH} is stale: run python -m lqrfl_ros.tools.foxglove_layout --write',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
