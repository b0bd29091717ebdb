"""
The Foxglove layout of the suite (``config/foxglove_layout.json``), built with foxglove-sdk.

A 3D panel of ``/arm_markers`` looking down on the arm plane of ``base_link``, whose
publish tool sends a clicked point to ``/target_point``; plots of the joint angles against
the reference, the torques, the LQR weights and the gain's first row; the diagnostics.
The file is generated from :func:`suite_layout` (``python -m lqrfl_ros.tools.foxglove_layout
--write``), and a test checks that it is current. ``--namespace NS --out FILE`` writes the
layout of a suite run with ``lqrfl run --namespace NS``.
"""

import argparse
import json
from pathlib import Path
import sys

import foxglove.layouts as fl
from lqrfl_ros.core.generated_files import write_generated_file
from lqrfl_ros.ros import topics
from lqrfl_ros.suite.namespaces import check_namespace

LAYOUT_PATH = Path(__file__).resolve().parents[2] / 'config' / 'foxglove_layout.json'
FRAME = 'base_link'


def _plot(title, series, y_label):
    """Return a plot of ``series`` = [(message path, label)] against the receive time."""
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label, timestamp_method='receiveTime')
               for path, label in series],
        show_legend=True, y_axis_label=y_label))


def suite_layout(namespace=''):
    """Return the layout of a suite in ``namespace`` (absolute, '' for the root)."""
    def topic(name):
        # Relative suite topics move into the namespace; absolute ones stay.
        return name if name.startswith('/') else f'{namespace}/{name}'

    def indexed(name, field, labels):
        return [(f'{topic(name)}.{field}[{k}]', label) for k, label in enumerate(labels)]

    scene = fl.ThreeDeePanel(title='arm', config=fl.ThreeDeeConfig(
        follow_tf=FRAME,
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=1.5, phi=0.0,
                                            theta_offset=0.0, target_offset=(0.0, 0.2, 0.0)),
        topics={topic(topics.ARM_MARKERS): fl.BaseRendererRosMarkerTopicSettings(visible=True)},
        layers={'grid': fl.BaseRendererGridLayerSettings(frame_id=FRAME, size=1.0,
                                                         divisions=10)},
        publish=fl.ThreeDeePublishSettings(type='point', point_topic=topic(topics.TARGET_POINT))))
    states = indexed(topics.JOINT_STATES, 'position', ('q1', 'q2'))
    references = indexed(topics.DESIRED_JOINT_STATES, 'position', ('q1 ref', 'q2 ref'))
    joints = _plot('joint angles', [states[0], references[0], states[1], references[1]], 'rad')
    torques = _plot('torques', indexed(topics.JOINT_TORQUE_CMD, 'data', ('tau1', 'tau2')),
                    'N m')
    weights = _plot('LQR weights', indexed(topics.LQR_WEIGHTS, 'data',
                                           ('q1', 'q2', 'q3', 'q4', 'r')), '')
    gain = _plot('gain, joint 1 row', indexed(topics.LQR_GAIN, 'data',
                                              ('K11', 'K12', 'K13', 'K14')), '')
    diagnostics = fl.DiagnosticsSummaryPanel(
        title='diagnostics',
        config=fl.DiagnosticsSummaryConfig(topic_to_render=topic(topics.DIAGNOSTICS),
                                           sort_by_level=True))

    def column(*panels):
        return fl.SplitContainer(direction='column', items=[
            fl.SplitItem(proportion=1, content=panel) for panel in panels])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=2, content=column(scene, diagnostics)),
        fl.SplitItem(proportion=2, content=column(joints, torques)),
        fl.SplitItem(proportion=1, content=column(weights, gain))]))


def layout_text(namespace=''):
    """Return the layout as the file holds it: indented JSON and a final newline."""
    return json.dumps(json.loads(suite_layout(namespace).to_json()), indent=2) + '\n'


def main(argv=None):
    """Write (``--write``, ``--out``) or check (``--check``, exit 1 if stale) a layout file."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    action = parser.add_mutually_exclusive_group(required=True)
    action.add_argument('--write', action='store_true', help='write the shipped layout file')
    action.add_argument('--check', action='store_true', help='exit 1 if the file is stale')
    action.add_argument('--out', type=Path, metavar='FILE',
                        help='write the layout of --namespace to FILE')
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='with --out: the namespace of the suite (lqrfl run --namespace)')
    args = parser.parse_args(argv)
    if args.namespace and args.out is None:
        parser.error('--namespace goes with --out: the shipped file is the root namespace')
    if args.write or args.out is not None:
        path = args.out or LAYOUT_PATH
        try:
            write_generated_file(path, layout_text(check_namespace(args.namespace)))
        except (ValueError, OSError) as exc:
            parser.error(str(exc))
        print(f'wrote {path}')
        return 0
    if LAYOUT_PATH.read_text() != layout_text():
        print(f'{LAYOUT_PATH} is stale: run python -m lqrfl_ros.tools.foxglove_layout --write',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
