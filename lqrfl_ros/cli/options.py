"""Command-line options shared by the subcommands that run the loop."""

from lqrfl_ros.core.arm.linear_models import MODELS
from lqrfl_ros.core.sim.simulation import Rates


def add_model(parser):
    """Add ``--model``: the linear model of the LQR designs compared."""
    parser.add_argument('--model', choices=MODELS, default='paper',
                        help='linear model the LQR is designed on (default: %(default)s, '
                             'Eq. 22-23; exact: Eq. 9 linearized along the reference)')


def add_rates(parser):
    """Add the three loop rates."""
    parser.add_argument('--control-rate', type=float, default=Rates.control,
                        help='state / control rate in Hz (default: %(default)s)')
    parser.add_argument('--supervisor-rate', type=float, default=Rates.supervisor,
                        help='fuzzy supervisor rate in Hz (default: %(default)s)')
    parser.add_argument('--physics-rate', type=float, default=Rates.physics,
                        help='plant integration rate in Hz (default: %(default)s)')


def rates_from(args):
    """Return the Rates the options give (raises RateError for incompatible rates)."""
    return Rates(physics=args.physics_rate, control=args.control_rate,
                 supervisor=args.supervisor_rate)
