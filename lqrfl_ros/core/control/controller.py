"""
The controller interface every closed loop of the project drives, for one loop or N.

A controller turns the measured state ``x = [q1, q2, dq1, dq2]`` and the reference
``(q_ref, dq_ref, ddq_ref)`` at time ``t`` into joint torques. Every controller also shows
its state-feedback gain ``gain`` (2x4, the feedback on the error ``x_ref - x``; 2x6 for a
law with joint integrators, the last two columns on their state, ``core/control/lqi.py``)
and the linear model ``(a, b)`` it was designed on, so its closed loop can be checked like
an LQR's (``core/control/stability.py``); ``a`` and ``b`` are None where no model applies.
A law that keeps a state from step to step (an integrator, advanced by the time between
successive calls) clears it with :meth:`Controller.reset`; the loops reset it at the start.

A controller that uses the reference acceleration ``ddq_ref`` says so
(``uses_acceleration``), so that a loop which has the acceleration only at a cost (the node
suite: a second reference topic) feeds it to those alone; the others get zeros.

A *tunable* controller has LQR weights ``q_diag`` (4 values) and ``r`` that the fuzzy
supervisor may replace online through :meth:`Controller.set_weights`.

One class computes the torques of one loop or of N loops at once, through one torque law
(:meth:`Controller._torques`) written on the state and reference components: Python
floats for the one loop its constructor builds, arrays of N values for the N loops
:meth:`Controller.stack` makes of N such controllers (each loop keeps its own design). The
one-loop path keeps the speed of float arithmetic, as ``dynamics`` does for the arm, and
both paths do the same operations in the same order.

- One loop: ``torque(t, x, q_ref, dq_ref, ddq_ref)`` with ``x`` (4,) and the reference
  (2,) each returns (2,); the attributes are the loop's (``gain`` (2, 4), ``q_diag`` (4,)).
- N loops (``batched``): ``x`` is (4, N), component first, the reference (2, N) or (2, 1)
  (one for every loop), and the torques come back as (2, N); the attributes have a leading
  N (``gain`` (N, 2, 4), ``q_diag`` (N, 4), ``r`` (N,)). A loop whose gain redesign is
  refused keeps its previous gain and weights, and its error is kept in ``errors`` (loop
  index -> message), as the one-loop controller raises it.
"""

import abc
import math

from lqrfl_ros.core.arm.linear_models import gravity_jacobian
from lqrfl_ros.core.validation import as_array
import numpy as np


class NotTunableError(TypeError):
    """Weights given to a controller that has none."""


class StackError(ValueError):
    """Controllers that cannot form one N-loop controller (mixed classes or options)."""


def matvec(matrix, vector):
    """
    Return ``matrix @ vector`` as a list of rows, the products summed in column order.

    ``matrix`` is a nested sequence of rows and ``vector`` a sequence; their entries are
    floats (one loop) or arrays of one value per loop (N loops).
    """
    rows = []
    for row in matrix:
        total = row[0] * vector[0]
        # Indexing, not zip over slices: slicing costs more than the sum at this size.
        for k in range(1, len(vector)):
            total = total + row[k] * vector[k]
        rows.append(total)
    return rows


_ONE_LOOP = (('x', (4,)), ('q_ref', (2,)), ('dq_ref', (2,)), ('ddq_ref', (2,)))


def _one_loop(x, q_ref, dq_ref, ddq_ref):
    """
    Return the state and the reference of one loop as lists of floats, checked.

    The checks are :func:`~lqrfl_ros.core.validation.as_array`'s (shape, finite), done on
    the control step's fast path with one conversion per argument and one sum; where they
    fail, as_array names what is wrong.
    """
    # No dtype conversion: integers and booleans compute as the floats they equal, and
    # anything else fails the sum (then as_array below says what is wrong).
    try:
        arrays = np.asarray(x), np.asarray(q_ref), np.asarray(dq_ref), np.asarray(ddq_ref)
        if (arrays[0].shape, arrays[1].shape, arrays[2].shape, arrays[3].shape) == _SHAPES:
            values = (arrays[0].tolist(), arrays[1].tolist(), arrays[2].tolist(),
                      arrays[3].tolist())
            if math.isfinite(sum(values[0] + values[1] + values[2] + values[3])):
                return values
    except (TypeError, ValueError):
        pass
    # A wrong shape or value, or finite values whose sum overflowed.
    return [as_array(value, shape, name).tolist() for value, (name, shape) in
            zip((x, q_ref, dq_ref, ddq_ref), _ONE_LOOP)]


_SHAPES = tuple(shape for _, shape in _ONE_LOOP)


class Controller(abc.ABC):
    """Base class of the controllers; see the module docstring for the contract."""

    #: True for the controllers whose LQR weights the supervisor may retune.
    tunable = False
    #: True for the controllers whose torque depends on ``ddq_ref``.
    uses_acceleration = False
    gain = None
    a = None
    b = None
    #: The constants of the gravity torques the law adds (``dynamics.gravity_constants``),
    #: None for a law without gravity compensation.
    gravity = None
    #: Attributes that must be equal in every loop of a stack.
    shared = ()
    #: Per-loop attributes a stack holds with a leading N (arrays, or floats as (N,));
    #: one that is None in the first loop stays None.
    per_loop = ()
    #: Whether this object holds N loops (from :meth:`stack`) rather than one.
    batched = False
    count = 1

    @classmethod
    def stack(cls, controllers):
        """
        Return one controller of this class running the N loops of ``controllers``.

        :raises StackError: for an empty list, another class or unequal ``shared``
            options.
        """
        controllers = list(controllers)
        if not controllers:
            raise StackError('a stack needs at least one controller')
        first = controllers[0]
        for controller in controllers:
            if type(controller) is not cls:
                raise StackError(f'a {cls.__name__} stack cannot hold a '
                                 f'{type(controller).__name__}')
            for name in cls.shared:
                if getattr(controller, name) != getattr(first, name):
                    raise StackError(f'every loop of a stack needs the same {name}, got '
                                     f'{getattr(first, name)!r} and '
                                     f'{getattr(controller, name)!r}')
        stacked = cls.__new__(cls)
        stacked.__dict__.update(first.__dict__)
        stacked.batched, stacked.count, stacked.errors = True, len(controllers), {}
        for name in cls.per_loop:
            values = [getattr(c, name) for c in controllers]
            setattr(stacked, name, None if values[0] is None else np.stack(
                [np.asarray(value, dtype=float) for value in values]))
        stacked._stacked(controllers)
        stacked._prepare()
        return stacked

    def _stacked(self, controllers):
        """Take over the per-loop state that ``per_loop`` does not cover (a hook)."""

    def _prepare(self):
        """Build the operands the torque law reads from the per-loop attributes."""

    def operands(self, value):
        """
        Return a per-loop matrix or vector as the torque law reads it.

        One loop: nested lists of floats. N loops: the loop axis moved last (one array of
        N values per entry), so an entry is a plain elementwise operand.
        """
        if not self.batched:
            return np.asarray(value, dtype=float).tolist()
        return np.ascontiguousarray(np.moveaxis(np.asarray(value, dtype=float), 0, -1))

    @property
    def trig(self):
        """Return the ``(cos, sin)`` that fit the operands: math's for one loop, numpy's."""
        return (np.cos, np.sin) if self.batched else (math.cos, math.sin)

    @property
    def lib(self):
        """Return the module whose functions fit the operands: math for one loop, numpy."""
        return np if self.batched else math

    def loop_model(self, a, b, q):
        """
        Return the model ``gain`` closes the loop on, for an arm linearized as ``(a, b)``.

        ``(a, b)`` is the arm's Jacobian (4 states) at ``q``; a law's own terms that depend
        on the state besides the gain are added (the slope of a gravity compensation,
        ``B [dg/dq, 0]``), and its own states appended (an LQI's integrators).
        """
        if self.gravity is None:
            return a, b
        a = np.array(a, dtype=float)
        a[2:, :2] += np.asarray(b)[2:] @ gravity_jacobian(self.gravity, q)
        return a, b

    def reset(self):
        """
        Return the controller's own state to that of a new one (a new run, a restart).

        The state a law keeps from step to step (an integrator) is cleared; the design
        (gains, weights) stays. Laws without such state have nothing to clear.
        """

    def torque(self, t, x, q_ref, dq_ref, ddq_ref):
        """
        Return the joint torques for the measured state ``x`` and the reference at ``t``.

        One loop: (2,) from ``x`` (4,) and a reference of (2,) each. N loops: (2, N) from
        ``x`` (4, N) and a reference of (2, N) or (2, 1) each (not re-checked, the batched
        loop's fast path).
        """
        if self.batched:
            return np.array(self._torques(t, x, q_ref, dq_ref, ddq_ref))
        return np.array(self._torques(t, *_one_loop(x, q_ref, dq_ref, ddq_ref)))

    @abc.abstractmethod
    def _torques(self, t, x, q_ref, dq_ref, ddq_ref):
        """
        Return the two joint torques from the components of the state and the reference.

        ``x`` holds 4 components and each reference 2, floats (one loop) or arrays of N
        values (N loops); the torques come back likewise.
        """

    def set_weights(self, q_diag, r, rows=None):
        """Redesign for ``Q = diag(q_diag)``, ``R = r I``; only tunable controllers can."""
        raise NotTunableError(f'{type(self).__name__} has no LQR weights to set; only LQR '
                              'designs take weights from the supervisor')

    def weights(self):
        """Return the weights ``(q_diag (N, 4), r (N,))`` of a stack's loops, NaN if none."""
        if self.tunable:
            return self.q_diag, self.r
        return np.full((self.count, 4), np.nan), np.full(self.count, np.nan)

    def fail(self, row, exc):
        """Record why loop ``row`` of a stack stops (the first reason is kept)."""
        self.errors.setdefault(int(row), f'{type(exc).__name__}: {exc}')
