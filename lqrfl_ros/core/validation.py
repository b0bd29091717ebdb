"""
Input checks shared by the core: coerce to float arrays, check shapes and finiteness.

Every public core function passes its array arguments through here, so a wrong shape or a
NaN fails early with a message that names the argument and says what was expected.
"""

from dataclasses import fields
import math

import numpy as np

_SMALL = 16


class ShapeError(ValueError):
    """An array argument has the wrong shape."""


class NonFiniteError(ValueError):
    """An array argument holds NaN or Inf."""


def as_array(value, shape, name, finite=True):
    """
    Return ``value`` as a float ndarray of ``shape``, or raise.

    :param value: anything ``np.asarray`` accepts.
    :param shape: the expected shape, a tuple of ints.
    :param name: the argument name used in error messages.
    :param finite: also require every element to be finite.
    :raises TypeError: if ``value`` is not numeric.
    :raises ShapeError: if the shape differs.
    :raises NonFiniteError: if ``finite`` and an element is NaN or Inf.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f'{name} must be numeric, got {value!r}') from exc
    if array.shape != tuple(shape):
        raise ShapeError(f'{name} must have shape {tuple(shape)}, got {array.shape}')
    if finite and not _all_finite(array):
        raise NonFiniteError(f'{name} must be finite, got {array.tolist()}')
    return array


def _all_finite(array):
    # Small arrays sit on every control step: plain Python beats a numpy reduction there.
    if array.size <= _SMALL:
        return all(map(math.isfinite, array.ravel().tolist()))
    return bool(np.isfinite(array).all())


def as_scalar(value, name, finite=True):
    """Return ``value`` as a Python float, or raise like :func:`as_array`."""
    # Python floats arrive on every control step; they skip the array round trip.
    if type(value) is float and (math.isfinite(value) or not finite):
        return value
    return float(as_array(value, (), name, finite))


def as_positive(value, name):
    """Return ``value`` as a float that is finite and > 0, or raise ValueError."""
    number = as_scalar(value, name)
    if number <= 0.0:
        raise ValueError(f'{name} must be > 0, got {number}')
    return number


def as_count(value, name, error=ValueError, minimum=0):
    """
    Return ``value`` if it is an integer >= ``minimum`` (not a bool), or raise ``error``.

    Counts and seeds of configuration files: a float or a string is refused rather than
    rounded, so a typo cannot become a different run.

    :param error: the ValueError subclass to raise, so a file's readers report their own.
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        what = {0: 'a non-negative integer', 1: 'a positive integer'}.get(
            minimum, f'an integer >= {minimum}')
        raise error(f'{name} must be {what}, got {value!r}')
    return value


def as_positive_int(value, name, error=ValueError):
    """Return ``value`` if it is an integer >= 1 (not a bool), or raise ``error``."""
    return as_count(value, name, error, minimum=1)


def from_mapping(cls, values, what, error=ValueError):
    """
    Return the dataclass ``cls`` built from the mapping ``values`` (a YAML section, say).

    :raises TypeError: if ``values`` is not a mapping.
    :raises error: naming the unknown keys (``what``: what one key is) and the known ones.
    """
    if not isinstance(values, dict):
        raise TypeError(f'{what}s must be a mapping, got {type(values).__name__}')
    known = [field.name for field in fields(cls)]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise error(f'unknown {what}(s) {unknown}; expected some of {sorted(known)}')
    return cls(**values)
