"""
Command-line options shared by the subcommands.

Output paths follow one rule in every command: the directories an output path needs are
created if missing, before the command runs (the parent of an ``output_file``, an
``output_dir`` itself); a directory that cannot be made is one error line and exit 2. When
the command ends, however it ends, the directories it created and left empty are removed:
a rejected command line, or one that writes nothing (``lqrfl robustness --replay``), leaves
nothing behind.
"""

import argparse
from contextlib import contextmanager
import math
from pathlib import Path
import sys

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


class OutputFile(type(Path())):
    """An output file's path (argument type): its parent directory is made before a run."""

    def directory(self):
        """Return the directory this output needs."""
        return self.parent


class OutputDir(type(Path())):
    """An output directory's path (argument type): it is made before a run."""

    def directory(self):
        """Return the directory this output needs."""
        return self


def output_file(text):
    """Argument type of an output file."""
    return OutputFile(text)


def output_dir(text):
    """Argument type of an output directory."""
    return OutputDir(text)


@contextmanager
def output_directories(args):
    """
    Create the directories every output path of ``args`` (a parsed Namespace) needs.

    When the block ends, by return or by an exception, the directories created here that
    are still empty are removed (innermost first).

    :raises OutputPathError: naming the directory that could not be made, and why.
    """
    created = []
    try:
        for value in vars(args).values():
            if isinstance(value, (OutputFile, OutputDir)):
                _make_directory(value.directory(), value, created)
        yield
    finally:
        for directory in reversed(created):
            try:
                directory.rmdir()
            except OSError:  # holds what the command wrote, or is gone: keep it
                pass


def _make_directory(directory, value, created):
    """Make ``directory`` and its missing parents, outermost first; append each to ``created``."""
    missing = [d for d in (directory, *directory.parents) if not d.is_dir()]
    for path in reversed(missing):
        try:
            path.mkdir()
        except FileExistsError:
            if not path.is_dir():
                raise OutputPathError(f'cannot create the directory {directory} for {value}: '
                                      f'{path} is a file') from None
        except OSError as exc:
            raise OutputPathError(f'cannot create the directory {directory} for {value}: '
                                  f'{exc.strerror}') from None
        else:
            created.append(path)


class OutputPathError(ValueError):
    """An output path whose directory cannot be made."""


def positive_seconds(text):
    """Argument type of a duration: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (value > 0.0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f'must be a finite number of seconds > 0, got {text}')
    return value


def positive_int(text):
    """Argument type of a count: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be an integer >= 1, got {text}')
    return value


def port_number(text):
    """Argument type of a TCP port: an integer 0..65535 (0: the system picks a free one)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f'must be a port 0..65535, got {text}')
    return value


def rates_from(args):
    """Return the Rates the options give (raises RateError for incompatible rates)."""
    return Rates(physics=args.physics_rate, control=args.control_rate,
                 supervisor=args.supervisor_rate)


def progress_bar(total, quiet, unit='run', desc='rollouts'):
    """
    Return ``(update, close)`` of a progress bar over ``total`` items on stderr (tqdm).

    ``update(count)`` advances it by ``count``; with ``quiet`` both do nothing.
    """
    if quiet:
        return (lambda count: None), (lambda: None)
    from tqdm import tqdm
    bar = tqdm(total=total, unit=unit, desc=desc, file=sys.stderr, smoothing=0.1)
    return bar.update, bar.close
