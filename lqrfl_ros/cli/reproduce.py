"""``lqrfl reproduce``: the paper's Table 4 offline, LQR against LQR-FL."""

import json

from lqrfl_ros.analysis.plots import plot_all
from lqrfl_ros.analysis.reproduction import (comparison_table, json_metrics, run_table4,
                                             table4_metrics)
from lqrfl_ros.cli.options import add_model, add_rates, output_dir, output_file, rates_from


def register(subparsers):
    """Add the ``reproduce`` subcommand."""
    parser = subparsers.add_parser(
        'reproduce', help='run the Table 4 step offline and compare with the paper',
        description='Simulate the Table 4 scenario (step from rest to 75 / 45 deg, 10 s) '
                    'for LQR and LQR-FL on the nonlinear arm and print the transient '
                    "metrics beside the paper's Table 4.")
    add_model(parser)
    add_rates(parser)
    parser.add_argument('--json', type=output_file, metavar='PATH',
                        help='write the metrics as JSON')
    parser.add_argument('--plots', type=output_dir, metavar='DIR',
                        help='write PNG figures into DIR')
    parser.set_defaults(run=run)


def run(args):
    """Run both controllers, print the comparison, write the requested outputs."""
    rates = rates_from(args)
    results = run_table4(model=args.model, rates=rates)
    metrics = table4_metrics(results)
    print(f'Table 4 step, model={args.model}, rates (Hz): physics {rates.physics:g}, '
          f'control {rates.control:g}, supervisor {rates.supervisor:g}')
    print('Each cell: measured / paper.\n')
    print(comparison_table(metrics))
    if args.json:
        args.json.write_text(json.dumps(json_metrics(metrics), indent=2) + '\n')
        print(f'\nwrote {args.json}')
    if args.plots:
        for path in plot_all(results, args.plots):
            print(f'wrote {path}')
