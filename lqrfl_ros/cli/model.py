"""``lqrfl model``: the arm as MJCF and URDF files, from the parameters in force."""

import math

from lqrfl_ros.cli.options import output_file
from lqrfl_ros.core.arm.arm_config import load_arm_params
from lqrfl_ros.core.arm.model_files import mjcf, urdf


def register(subparsers):
    """Add the ``model`` subcommand."""
    parser = subparsers.add_parser(
        'model', help='write the arm as an MJCF (MuJoCo) or URDF file',
        description="Write the arm of a params file's /** arm section (default: "
                    'config/params.yaml) as MJCF, for MuJoCo and plant_sim engine:=mujoco, '
                    'and/or URDF, for Pinocchio or RViz: links, inertias, joints joint1 and '
                    'joint2, damping and armature, gravity (MJCF), two motors (MJCF).')
    parser.add_argument('--mjcf', type=output_file, metavar='FILE', help='write the MJCF here')
    parser.add_argument('--urdf', type=output_file, metavar='FILE', help='write the URDF here')
    parser.add_argument('--params-file', metavar='FILE',
                        help='the ROS 2 params file whose /** arm section is the arm '
                             '(default: config/params.yaml)')
    parser.add_argument('--physics-rate', type=float, default=1000.0, metavar='HZ',
                        help="MuJoCo's RK4 step rate written into the MJCF "
                             '(default: %(default)s)')
    parser.set_defaults(run=run)


def run(args):
    """Write the requested files."""
    if not args.mjcf and not args.urdf:
        raise ValueError('nothing to write: give --mjcf FILE and/or --urdf FILE')
    if not (args.physics_rate > 0.0 and math.isfinite(args.physics_rate)):
        raise ValueError(f'--physics-rate must be a finite rate > 0 Hz, got {args.physics_rate}')
    params = load_arm_params(args.params_file)
    for path, text in ((args.mjcf, lambda: mjcf(params, 1.0 / args.physics_rate)),
                       (args.urdf, lambda: urdf(params))):
        if path:
            path.write_text(text())
            print(f'wrote {path}')
    return 0
