"""
Load and check the fuzzy supervisor's rule base (``config/fuzzy.yaml``).

The result is an immutable :class:`RuleBase`. Every problem raises :class:`RuleBaseError`
(a ValueError) whose message names the file, the key and what to change, e.g.
``fuzzy.yaml: rules.NM.Z: unknown set 'X' for output q3; use one of ['S', 'M', 'B']``.
"""

from dataclasses import dataclass
import math
import os
from pathlib import Path
import stat

from lqrfl_ros.core.config_paths import config_path, parse_yaml
from lqrfl_ros.core.fuzzy.membership import MembershipError, MembershipFunction
import yaml

INPUT_NAMES = ('e', 'de')
OUTPUT_NAMES = ('q1', 'q2', 'q3', 'q4', 'r')
SELECTION_MODES = ('max_abs', 'joint1', 'joint2')
NO_RULE = '-'
TOP_KEYS = ('universe_samples', 'selection', 'inputs', 'outputs', 'rules', 'fallback')

# What a rule base may be. The inference tables grow with the sets of each variable and
# with how many of them overlap at one point (the rules that can fire in one cell of the
# input plane, and the groups of output sets the exact centroid sums over), so both are
# bounded; with these bounds a build takes milliseconds (doc/failure_behaviour.md).
MAX_FILE_BYTES = 64 * 1024
MAX_SETS = 12
MAX_OVERLAP = 3
MAX_UNIVERSE_SAMPLES = 100_001


class RuleBaseError(ValueError):
    """The rule-base file or mapping is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class FuzzySet:
    """A named fuzzy set of a variable."""

    name: str
    mf: MembershipFunction


@dataclass(frozen=True)
class Variable:
    """A linguistic variable: its range ``[lo, hi]`` and its sets, in file order."""

    name: str
    lo: float
    hi: float
    sets: tuple

    @property
    def set_names(self):
        """Return the set names in file order."""
        return tuple(fuzzy_set.name for fuzzy_set in self.sets)


@dataclass(frozen=True)
class Rule:
    """``IF e is e_set AND de is de_set THEN q1 is then[0], ..., r is then[4]``."""

    e_set: str
    de_set: str
    then: tuple


@dataclass(frozen=True)
class RuleBase:
    """
    A checked Mamdani rule base.

    ``inputs`` are the variables ``e``, ``de``; ``outputs`` are ``q1..q4, r`` in that
    order; ``fallback`` holds the five output values used where no rule fires.
    """

    inputs: tuple
    outputs: tuple
    rules: tuple
    fallback: tuple
    selection: str
    universe_samples: int
    source: str


def load_rule_base(path):
    """
    Read and check a rule-base YAML file; raise :class:`RuleBaseError` on any problem.

    Only a regular file of at most :data:`MAX_FILE_BYTES` is read: a device, a FIFO or a
    directory is refused before it is opened, so ``/dev/zero`` cannot fill the memory nor
    a FIFO block the caller.
    """
    path = Path(path)
    try:
        text = _read_bounded(path)
    except OSError as exc:
        raise RuleBaseError(f'{path}: cannot read the rule-base file ({exc.strerror})') \
            from exc
    except UnicodeDecodeError as exc:
        raise RuleBaseError(f'{path}: not a text file ({exc.reason} at byte {exc.start})') \
            from exc
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as exc:
        raise RuleBaseError(f'{path}: invalid YAML: {exc}') from exc
    return parse_rule_base(data, source=str(path))


def _read_bounded(path):
    """Return the text of the regular file ``path``, refused if longer than the bound."""
    if not stat.S_ISREG(os.stat(path).st_mode):
        raise RuleBaseError(f'{path}: not a regular file; give a rule-base YAML file')
    # O_NONBLOCK: should the path turn into a FIFO after the check, open does not wait.
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    with os.fdopen(fd, 'rb') as stream:
        if not stat.S_ISREG(os.fstat(stream.fileno()).st_mode):
            raise RuleBaseError(f'{path}: not a regular file; give a rule-base YAML file')
        data = stream.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise RuleBaseError(f'{path}: longer than {MAX_FILE_BYTES} bytes; a rule base of '
                            f'{MAX_SETS} sets per variable fits in far less')
    return data.decode()


def paper_rule_base():
    """Return the rule base of the package's ``config/fuzzy.yaml``."""
    return load_rule_base(config_path('fuzzy.yaml'))


def parse_rule_base(data, source='<rule base>'):
    """Check a mapping shaped like ``config/fuzzy.yaml`` and return a :class:`RuleBase`."""
    _check_keys(data, TOP_KEYS, source, 'top level')
    inputs = tuple(_parse_variable(data['inputs'], name, source, f'inputs.{name}')
                   for name in _check_keys(data['inputs'], INPUT_NAMES, source, 'inputs'))
    outputs = tuple(_parse_variable(data['outputs'], name, source, f'outputs.{name}')
                    for name in _check_keys(data['outputs'], OUTPUT_NAMES, source,
                                            'outputs'))
    selection = data['selection']
    if selection not in SELECTION_MODES:
        _fail(source, 'selection', f'unknown mode {selection!r}; use one of '
                                   f'{list(SELECTION_MODES)}')
    samples = data['universe_samples']
    if isinstance(samples, bool) or not isinstance(samples, int) \
            or not 2 <= samples <= MAX_UNIVERSE_SAMPLES:
        _fail(source, 'universe_samples', f'must be an integer in [2, '
                                          f'{MAX_UNIVERSE_SAMPLES}], got {samples!r}')
    fallback = tuple(_number(data['fallback'][name], source, f'fallback.{name}')
                     for name in _check_keys(data['fallback'], OUTPUT_NAMES, source,
                                             'fallback'))
    return RuleBase(inputs=inputs, outputs=outputs,
                    rules=_parse_rules(data['rules'], inputs, outputs, source),
                    fallback=fallback, selection=selection, universe_samples=samples,
                    source=source)


def _fail(source, key, problem):
    raise RuleBaseError(f'{source}: {key}: {problem}')


def _check_keys(mapping, expected, source, key):
    """Require ``mapping`` to be a dict with exactly the ``expected`` keys; return them."""
    if not isinstance(mapping, dict):
        _fail(source, key, f'must be a mapping with keys {list(expected)}, got '
                           f'{type(mapping).__name__}')
    missing = [name for name in expected if name not in mapping]
    unknown = [name for name in mapping if name not in expected]
    if missing or unknown:
        _fail(source, key, f'missing keys {missing}, unknown keys {unknown}; expected '
                           f'exactly {list(expected)}')
    return expected


def _number(value, source, key):
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        _fail(source, key, f'must be a finite number, got {value!r}')
    return float(value)


def _parse_variable(variables, name, source, key):
    spec = variables[name]
    _check_keys(spec, ('range', 'sets'), source, key)
    bounds = spec['range']
    if not isinstance(bounds, list) or len(bounds) != 2:
        _fail(source, f'{key}.range', f'must be a list [lo, hi], got {bounds!r}')
    lo, hi = (_number(bound, source, f'{key}.range') for bound in bounds)
    if lo >= hi:
        _fail(source, f'{key}.range', f'needs lo < hi, got [{lo}, {hi}]')
    sets = spec['sets']
    if not isinstance(sets, dict) or not sets:
        _fail(source, f'{key}.sets', 'must be a non-empty mapping of set name to '
                                     '{shape, points}')
    if len(sets) > MAX_SETS:
        _fail(source, f'{key}.sets', f'{len(sets)} sets, at most {MAX_SETS} allowed')
    variable = Variable(name, lo, hi, tuple(
        FuzzySet(str(set_name), _parse_mf(set_spec, lo, hi, source, f'{key}.sets.{set_name}'))
        for set_name, set_spec in sets.items()))
    depth = overlap_depth(variable)
    if depth > MAX_OVERLAP:
        _fail(source, f'{key}.sets', f'{depth} sets overlap at one point, at most '
                                     f'{MAX_OVERLAP} may; narrow the supports')
    return variable


def overlap_depth(variable):
    """Return the most sets of ``variable`` that are nonzero at one point."""
    # Open supports (a, d): at a shared coordinate an end comes before a start.
    events = sorted(event for fuzzy_set in variable.sets for event in (
        (fuzzy_set.mf.corners[0], 1), (fuzzy_set.mf.corners[3], -1)))
    depth = deepest = 0
    for _, step in events:
        depth += step
        deepest = max(deepest, depth)
    return deepest


def overlapping_subsets(variable):
    """
    Return the groups of sets of ``variable`` nonzero together somewhere, as index tuples.

    Ordered by size, then as :func:`itertools.combinations` orders them. Supports are
    intervals, so a group overlaps when its largest left end is below its smallest right
    end, and no group holding one that does not overlap does: growing only the groups
    that overlap keeps the count at most ``len(sets) * 2 ** (depth - 1)``.
    """
    corners = [fuzzy_set.mf.corners for fuzzy_set in variable.sets]
    level = [((k,), corners[k][0], corners[k][3]) for k in range(len(corners))
             if corners[k][0] < corners[k][3]]
    subsets = []
    while level:
        subsets.extend(subset for subset, _, _ in level)
        level = [(subset + (k,), max(left, corners[k][0]), min(right, corners[k][3]))
                 for subset, left, right in level for k in range(subset[-1] + 1, len(corners))
                 if max(left, corners[k][0]) < min(right, corners[k][3])]
    return subsets


def _parse_mf(spec, lo, hi, source, key):
    _check_keys(spec, ('shape', 'points'), source, key)
    try:
        mf = MembershipFunction(spec['shape'], spec['points'])
    except MembershipError as exc:
        _fail(source, key, str(exc))
    a, b, c, d = mf.corners
    if a < lo or d > hi:
        _fail(source, key, f'breakpoints {list(mf.points)} leave the range [{lo}, {hi}]; '
                           'move them inside')
    if (a == b and a != lo) or (c == d and d != hi):
        _fail(source, key, f'breakpoints {list(mf.points)} make a vertical edge inside the '
                           'range; only shoulder sets at the range ends may have one')
    return mf


def _parse_rules(table, inputs, outputs, source):
    """Read Table 1: rows are ``e`` sets, columns ``de`` sets, cells 'q1 q2 q3 q4 / r'."""
    e_var, de_var = inputs
    rules = []
    for e_set in _check_keys(table, e_var.set_names, source, 'rules'):
        row = table[e_set]
        for de_set in _check_keys(row, de_var.set_names, source, f'rules.{e_set}'):
            cell = row[de_set]
            if cell is not None and cell != NO_RULE:
                rules.append(Rule(e_set, de_set, _parse_cell(
                    cell, outputs, source, f'rules.{e_set}.{de_set}')))
    return tuple(rules)


def _parse_cell(cell, outputs, source, key):
    parts = str(cell).split('/')
    q_sets, r_sets = (part.split() for part in parts) if len(parts) == 2 else ([], [])
    if len(q_sets) != len(OUTPUT_NAMES) - 1 or len(r_sets) != 1:
        _fail(source, key, f'cell {cell!r} must read "q1 q2 q3 q4 / r" (four sets, a slash, '
                           f"one set) or '{NO_RULE}' for no rule")
    then = tuple(q_sets + r_sets)
    for output, set_name in zip(outputs, then):
        if set_name not in output.set_names:
            _fail(source, key, f'unknown set {set_name!r} for output {output.name}; use one '
                               f'of {list(output.set_names)}')
    return then
