"""
The paper's layout of the fuzzy sets, as closed forms of each variable's range.

Inputs ``e``, ``de`` on ``[lo, hi]`` have five sets at the quarter points
``c_k = lo + k (hi - lo) / 4``: ``NB = trap(lo, lo, c0, c1)``, ``NM = tri(c0, c1, c2)``,
``Z = tri(c1, c2, c3)``, ``PM = tri(c2, c3, c4)``, ``PB = trap(c3, c4, hi, hi)``. Outputs
on ``[lo, hi]`` have three, with ``m = (lo + hi) / 2``: ``S = tri(lo, lo, m)``,
``M = tri(lo, m, hi)``, ``B = tri(m, hi, hi)``. ``config/fuzzy.yaml`` is this layout on
the paper's ranges (doc/paper_reading.md gives the reading); :func:`rule_base_data`
writes a rule base of the same layout on other ranges and rules, as a mapping that
``rule_base.parse_rule_base`` checks and a YAML file of it that the supervisor loads.
"""

import copy

from lqrfl_ros.core.fuzzy.rule_base import (INPUT_NAMES, NO_RULE, OUTPUT_NAMES, parse_rule_base,
                                            RuleBaseError)

INPUT_SETS = ('NB', 'NM', 'Z', 'PM', 'PB')
OUTPUT_SETS = ('S', 'M', 'B')


def _range(bounds, name):
    """Return ``(lo, hi)`` as floats, refusing an empty or non-finite range."""
    try:
        lo, hi = (float(value) for value in bounds)
    except (TypeError, ValueError) as exc:
        raise RuleBaseError(f'{name}: a range is two numbers [lo, hi], got {bounds!r}') \
            from exc
    if not lo < hi or not all(abs(v) < float('inf') for v in (lo, hi)):
        raise RuleBaseError(f'{name}: a range needs finite lo < hi, got [{lo}, {hi}]')
    return lo, hi


def input_sets(lo, hi):
    """Return ``{set: {shape, points}}`` of an input on ``[lo, hi]``."""
    lo, hi = _range((lo, hi), 'input')
    c = [lo + k * (hi - lo) / 4.0 for k in range(5)]
    c[4] = hi
    return {'NB': {'shape': 'trap', 'points': [lo, lo, c[0], c[1]]},
            'NM': {'shape': 'tri', 'points': [c[0], c[1], c[2]]},
            'Z': {'shape': 'tri', 'points': [c[1], c[2], c[3]]},
            'PM': {'shape': 'tri', 'points': [c[2], c[3], c[4]]},
            'PB': {'shape': 'trap', 'points': [c[3], c[4], hi, hi]}}


def output_sets(lo, hi):
    """Return ``{set: {shape, points}}`` of an output on ``[lo, hi]``."""
    lo, hi = _range((lo, hi), 'output')
    m = (lo + hi) / 2.0
    return {'S': {'shape': 'tri', 'points': [lo, lo, m]},
            'M': {'shape': 'tri', 'points': [lo, m, hi]},
            'B': {'shape': 'tri', 'points': [m, hi, hi]}}


def rule_cell(then):
    """Return the YAML cell ``'q1 q2 q3 q4 / r'`` of five output set names."""
    then = list(then)
    if len(then) != len(OUTPUT_NAMES) or any(name not in OUTPUT_SETS for name in then):
        raise RuleBaseError(f'a rule names one of {list(OUTPUT_SETS)} for each of '
                            f'{list(OUTPUT_NAMES)}, got {then!r}')
    return f'{" ".join(then[:4])} / {then[4]}'


def rule_base_data(base, input_ranges=None, output_ranges=None, rules=None):
    """
    Return a copy of rule-base mapping ``base`` with other ranges or rules, checked.

    :param base: a mapping shaped like ``config/fuzzy.yaml`` (``yaml.safe_load`` of it).
    :param input_ranges: ``{'e': (lo, hi), 'de': (lo, hi)}`` (either may be left out);
        the sets are laid out on each new range as :func:`input_sets` does.
    :param output_ranges: ``{'q1': (lo, hi), ...}`` for any of ``q1..q4, r``, laid out as
        :func:`output_sets`; the fallback of a changed output becomes its range's middle.
    :param rules: ``{(e_set, de_set): (q1..q4, r set names)}`` replacing those cells.
    :raises RuleBaseError: naming the range, rule or key to fix.
    """
    data = copy.deepcopy(base)
    for name, bounds in (input_ranges or {}).items():
        if name not in INPUT_NAMES:
            raise RuleBaseError(f'unknown input {name!r}; inputs are {list(INPUT_NAMES)}')
        lo, hi = _range(bounds, f'inputs.{name}')
        data['inputs'][name] = {'range': [lo, hi], 'sets': input_sets(lo, hi)}
    for name, bounds in (output_ranges or {}).items():
        if name not in OUTPUT_NAMES:
            raise RuleBaseError(f'unknown output {name!r}; outputs are {list(OUTPUT_NAMES)}')
        lo, hi = _range(bounds, f'outputs.{name}')
        data['outputs'][name] = {'range': [lo, hi], 'sets': output_sets(lo, hi)}
        data['fallback'][name] = (lo + hi) / 2.0
    for (e_set, de_set), then in (rules or {}).items():
        if e_set not in INPUT_SETS or de_set not in INPUT_SETS:
            raise RuleBaseError(f'a rule is keyed by two of {list(INPUT_SETS)}, got '
                                f'{(e_set, de_set)!r}')
        data['rules'][e_set][de_set] = NO_RULE if then == NO_RULE else rule_cell(then)
    parse_rule_base(data, source='<tuned rule base>')
    return data
