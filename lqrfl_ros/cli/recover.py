"""``lqrfl recover``: turn an MCAP recording whose writer died into a finished file."""

from pathlib import Path

from lqrfl_ros.cli.options import output_file
from lqrfl_ros.tools.mcap_file import recover


def register(subparsers):
    """Add the ``recover`` subcommand."""
    parser = subparsers.add_parser(
        'recover', help='make a crashed MCAP recording readable by every MCAP reader',
        description='Read IN (an MCAP file whose writer was killed: no summary or footer, '
                    'perhaps a last record cut short) up to its last complete record and '
                    'write its schemas, channels and messages into OUT, finished with a '
                    'summary, indexes and a footer. Every chunk is checked against its CRC '
                    'and only intact ones are copied; the exit status is 1 when a corrupt '
                    'chunk was dropped (OUT then holds the intact data).')
    parser.add_argument('input', type=Path, metavar='IN', help='the crashed MCAP file')
    parser.add_argument('output', type=output_file, metavar='OUT',
                        help='the MCAP file to write (overwritten; not IN)')
    parser.set_defaults(run=run)


def run(args):
    """Recover ``args.input`` into ``args.output``; say what was copied and what dropped."""
    recovery = recover(args.input, args.output)
    total = sum(recovery.messages.values())
    print(f'recovered {total} messages from {args.input} into {args.output}')
    for topic, count in recovery.messages.items():
        print(f'  {topic}: {count}')
    if recovery.finished:
        print('the input was finished (it has its footer): nothing was missing')
    elif recovery.truncated:
        print(f'the input was truncated: its last {recovery.dropped_bytes} bytes, an '
              'incomplete record, were dropped')
    else:
        print('the input was not truncated: it ends after a complete record, without the '
              'summary and footer')
    if recovery.intact:
        return 0
    print(f'the input is corrupt: {len(recovery.corrupt_chunks)} chunk(s) failed their check '
          'and were not copied')
    for chunk in recovery.corrupt_chunks:
        print(f'  the chunk at byte {chunk.offset}: {chunk.reason}')
    print(f'{sum(recovery.lost.values())} messages were lost:')
    for topic, count in sorted(recovery.lost.items()):
        print(f'  {topic}: {count}')
    return 1
