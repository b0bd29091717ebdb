"""``lqrfl monitor``: a live terminal view of the running node suite."""

from lqrfl_ros.cli.options import positive_seconds


def register(subparsers):
    """Add the ``monitor`` subcommand."""
    parser = subparsers.add_parser(
        'monitor', help='show the running suite live in the terminal',
        description='Subscribe the topics of the node suite and show, refreshed until '
                    'Ctrl-C: joint angles and reference (deg), errors, torques, the LQR '
                    'weights q1..q4, r and gain K, the message rate of every topic and the '
                    'diagnostics of every node. Needs no ROS command line tools.')
    parser.add_argument('--once', action='store_true',
                        help='collect for about 2 s, print one view and exit')
    parser.add_argument('--period', type=positive_seconds, default=0.5, metavar='SECONDS',
                        help='redraw period in seconds (default: %(default)s)')
    parser.set_defaults(run=run)


def run(args):
    """Run the monitor until Ctrl-C (or once)."""
    from lqrfl_ros.tools.monitor import run_monitor  # rclpy only for this command
    return run_monitor(period=args.period, once=args.once)
