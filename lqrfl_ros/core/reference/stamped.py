"""
The reference a node answers a joint state with, in either time mode (ROS-free).

Every node that answers states with a reference (the controller, the supervisor) keeps
the references it receives in one of two ways, picked once by the time mode
(:func:`references_for`); both have ``put(stamp, reference)``, ``due(stamp)`` (the
reference to answer the state stamped ``stamp`` with, or None) and ``answered(stamp)``:

- realtime, :class:`LatestReference`: the latest reference, held to the state's stamp
  with its velocity (:func:`hold_reference`); every state is answered.
- lockstep, :class:`StampedReferences`: the references by stamp; the state stamped ``t``
  is answered once, with the reference stamped ``t``, and the older ones are dropped then,
  so the answer never depends on which message came first.

Stamps are integer nanoseconds; a reference is a tuple whose first two items are
``q_ref`` and ``dq_ref`` (arrays of shape (2,)).
"""

# The longest a reference is held with its velocity (s).
MAX_HOLD = 0.1


def hold_reference(stamp, reference, now):
    """
    Return the reference extrapolated to ``now`` with its velocity (first-order hold).

    The reference node may publish slower than the state; holding it with its velocity
    keeps a moving reference from lagging by up to one reference period. The hold is
    limited to ``MAX_HOLD`` so a stalled reference node does not send the arm away.
    """
    q_ref, dq_ref = reference[:2]
    elapsed = min(max((now - stamp) * 1e-9, 0.0), MAX_HOLD)
    return (q_ref + dq_ref * elapsed, *reference[1:])


class LatestReference:
    """Realtime: the latest reference, held to each state's stamp."""

    def __init__(self):
        """Hold no reference yet: no state is answered before the first."""
        self.latest = None

    def put(self, stamp, reference):
        """Take ``reference`` stamped ``stamp`` (ns) as the latest."""
        self.latest = (stamp, reference)

    def due(self, stamp):
        """Return the latest reference held to ``stamp``, or None before the first."""
        return None if self.latest is None else hold_reference(*self.latest, stamp)

    def answered(self, stamp):
        """Note that the state stamped ``stamp`` was answered: nothing to drop in realtime."""


class StampedReferences:
    """Lockstep: the references by stamp, each state answered once with its own."""

    def __init__(self):
        """Hold no reference, and no state answered yet."""
        self._references = {}
        self._answered = None

    def put(self, stamp, reference):
        """Keep ``reference`` for the state stamped ``stamp`` (ns)."""
        self._references[stamp] = reference

    def due(self, stamp):
        """Return the reference stamped ``stamp``, or None if there is none or it was used."""
        return None if stamp == self._answered else self._references.get(stamp)

    def answered(self, stamp):
        """Note that the state stamped ``stamp`` was answered; drop its reference and older."""
        self._answered = stamp
        self._references = {t: r for t, r in self._references.items() if t > stamp}


def references_for(lockstep):
    """Return the empty references of the time mode: :class:`StampedReferences` in lockstep."""
    return StampedReferences() if lockstep else LatestReference()
