"""``lqrfl results``: the headline results of README.md and doc/, from the commands' outputs."""

import json
from pathlib import Path

from lqrfl_ros.analysis.headline import generated_files, HEADLINES, write_summary
from lqrfl_ros.core.config_paths import config_dir
from lqrfl_ros.core.generated_files import write_generated_file


def register(subparsers):
    """Add the ``results`` subcommand."""
    parser = subparsers.add_parser(
        'results', help='regenerate the results in README.md and doc/ from command outputs',
        description='Distill the JSON written by lqrfl reproduce --json, lqrfl robustness, '
                    'lqrfl tune and lqrfl score into doc/results/ (a JSON summary of what the '
                    'headline shows), render each as Markdown beside it and put it into '
                    'README.md and doc/*.md between <!-- results: NAME --> and <!-- /results -->. '
                    'Without a source, re-render from the committed summaries. --check '
                    'lists the files that differ from what the summaries give.')
    for name, headline in HEADLINES.items():
        parser.add_argument(f'--{name}', type=Path, metavar='JSON',
                            help=f'the output of {headline.source}')
    parser.add_argument('--check', action='store_true',
                        help='exit 1 if a generated file differs from the summaries')
    parser.add_argument('--root', type=Path, default=config_dir().parent, metavar='DIR',
                        help='the source tree (default: %(default)s)')
    parser.set_defaults(run=run)


def run(args):
    """Write the summaries given, then every generated file (or check them)."""
    sources = {name: getattr(args, name) for name in HEADLINES if getattr(args, name)}
    if args.check and sources:
        raise ValueError('--check reads the committed summaries: give no source with it')
    for name, path in sources.items():
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f'--{name} {path}: not JSON ({exc})') from None
        print(f'wrote {write_summary(args.root, name, data)}')
    stale = 0
    for path, text in generated_files(args.root).items():
        if path.is_file() and path.read_text() == text:
            continue
        if args.check:
            print(f'{path} differs from the summaries: run lqrfl results')
            stale += 1
        else:
            print(f'wrote {write_generated_file(path, text)}')
    return 1 if stale else 0
