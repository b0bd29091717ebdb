"""
How a campaign draws one uncertain parameter around its nominal value.

A campaign file entry (``"+/- 10 %"``, ``{std: S}``, ``{mean: M, std: S}``,
``{uniform: [lo, hi]}``, a list of values or a number) becomes a :class:`Distribution`;
:func:`check_distribution` refuses one that can give a parameter a value it cannot take.
"""

from dataclasses import dataclass
import math
import re

from lqrfl_ros.analysis.robustness.errors import RobustnessError
from lqrfl_ros.analysis.robustness.parameters import POSITIVE, SIGNED

# Normal draws are truncated at this many standard deviations.
TRUNCATE_STD = 5.0
_PERCENT = re.compile(r'^\s*\+/-\s*([-+0-9.eE]+)\s*%\s*$')


@dataclass(frozen=True)
class Distribution:
    """
    How one parameter is drawn around its nominal value.

    ``kind`` is ``percent`` (``values = (x,)``: uniform in nominal * (1 +- x / 100)),
    ``normal`` (``(mean, std)``, mean None for the nominal; truncated at
    :data:`TRUNCATE_STD`), ``uniform`` (``(lo, hi)``), ``choice`` (one of ``values``, each
    equally likely) or ``fixed`` (``(value,)``).
    """

    kind: str
    values: tuple

    def draw(self, rng, nominal):
        """Return one value drawn with ``rng`` around ``nominal``."""
        if self.kind == 'percent':
            return nominal * (1.0 + self.values[0] / 100.0 * rng.uniform(-1.0, 1.0))
        if self.kind == 'normal':
            mean, std = self.values
            z = min(max(rng.standard_normal(), -TRUNCATE_STD), TRUNCATE_STD)
            return (nominal if mean is None else mean) + std * z
        if self.kind == 'uniform':
            return rng.uniform(*self.values)
        if self.kind == 'choice':
            return self.values[int(rng.integers(len(self.values)))]
        return self.values[0]

    def bounds(self, nominal):
        """Return the smallest and largest values a draw can take."""
        if self.kind == 'percent':
            spread = abs(nominal) * self.values[0] / 100.0
            return nominal - spread, nominal + spread
        if self.kind == 'normal':
            mean, std = self.values
            centre = nominal if mean is None else mean
            return centre - TRUNCATE_STD * std, centre + TRUNCATE_STD * std
        return min(self.values), max(self.values)

    def describe(self):
        """Return the distribution as the report shows it."""
        if self.kind == 'percent':
            return f'+/- {self.values[0]:g} % (uniform)'
        if self.kind == 'normal':
            mean, std = self.values
            return f'normal, mean {"nominal" if mean is None else f"{mean:g}"}, std {std:g}'
        if self.kind == 'uniform':
            return f'uniform [{self.values[0]:g}, {self.values[1]:g}]'
        if self.kind == 'choice':
            return 'one of [' + ', '.join(f'{value:g}' for value in self.values) + ']'
        return f'fixed {self.values[0]:g}'


def number(value, key):
    """Return ``value`` as a float if it is finite, an int or float but not a bool; else raise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise RobustnessError(f'{key}: must be a finite number, got {value!r}')
    return float(value)


def parse_distribution(spec, key):
    """
    Return the :class:`Distribution` of a campaign file entry.

    ``"+/- 10 %"``; ``{std: S}`` or ``{mean: M, std: S}`` (normal); ``{uniform: [lo, hi]}``;
    a list of values; or one number (fixed).
    """
    if isinstance(spec, str):
        match = _PERCENT.match(spec)
        if not match:
            raise RobustnessError(f'{key}: {spec!r} is not a distribution; write "+/- 10 %", '
                                  '{std: S}, {mean: M, std: S}, {uniform: [lo, hi]}, a list '
                                  'of values or a number')
        percent = number(float(match.group(1)), key)
        if percent < 0.0:
            raise RobustnessError(f'{key}: +/- {percent:g} %: the spread must be >= 0')
        return Distribution('percent', (percent,))
    if isinstance(spec, list):
        if not spec:
            raise RobustnessError(f'{key}: a list of values needs at least one value')
        return Distribution('choice', tuple(number(value, key) for value in spec))
    if isinstance(spec, dict):
        if set(spec) == {'uniform'}:
            bounds = spec['uniform']
            if not isinstance(bounds, list) or len(bounds) != 2:
                raise RobustnessError(f'{key}: uniform needs [lo, hi], got {bounds!r}')
            lo, hi = (number(value, key) for value in bounds)
            if lo > hi:
                raise RobustnessError(f'{key}: uniform [{lo:g}, {hi:g}] needs lo <= hi')
            return Distribution('uniform', (lo, hi))
        if 'std' in spec and set(spec) <= {'mean', 'std'}:
            std = number(spec['std'], f'{key}.std')
            if std < 0.0:
                raise RobustnessError(f'{key}: std must be >= 0, got {std:g}')
            mean = None if spec.get('mean') is None else number(spec['mean'], f'{key}.mean')
            return Distribution('normal', (mean, std))
        raise RobustnessError(f'{key}: a mapping must be {{std: S}}, {{mean: M, std: S}} or '
                              f'{{uniform: [lo, hi]}}, got keys {sorted(spec)}')
    return Distribution('fixed', (number(spec, key),))


def check_distribution(name, distribution, nominal, where='uncertain'):
    """Raise RobustnessError if ``distribution`` can give ``name`` a value it cannot take."""
    lo, _ = distribution.bounds(nominal)
    if name in POSITIVE and lo <= 0.0:
        how = ('the spread reaches' if distribution.kind in ('percent', 'normal')
               else 'the values reach')
        raise RobustnessError(f'{where}.{name}: {distribution.describe()} makes {name} '
                              f'non-positive ({how} {lo:g} from the nominal {nominal:g}); '
                              f'{name} must stay > 0')
    if name not in POSITIVE and name not in SIGNED and lo < 0.0:
        raise RobustnessError(f'{where}.{name}: {distribution.describe()} makes {name} '
                              f'negative (down to {lo:g}); it must stay >= 0')
