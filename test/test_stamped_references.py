"""The references a node answers states with, per time mode (core/reference/stamped.py)."""

from lqrfl_ros.core.reference.stamped import (LatestReference, MAX_HOLD, references_for,
                                              StampedReferences)
import numpy as np
from numpy.testing import assert_allclose

Q, DQ = np.array([0.1, 0.2]), np.array([1.0, -2.0])


def test_realtime_answers_every_state_with_the_latest_reference_held():
    references = references_for(lockstep=False)
    assert isinstance(references, LatestReference) and references.due(5) is None
    references.put(1_000_000_000, (Q, DQ))
    for stamp, held in ((1_010_000_000, 0.01), (900_000_000, 0.0), (9e9, MAX_HOLD)):
        q, dq = references.due(stamp)
        # q + dq t: one multiply and one add, to rounding.
        assert_allclose(q, Q + DQ * held, rtol=0.0, atol=1e-15)
        assert dq is DQ
        references.answered(stamp)
    assert references.due(2_000_000_000) is not None


def test_lockstep_answers_each_state_once_with_its_own_reference():
    references = references_for(lockstep=True)
    assert isinstance(references, StampedReferences)
    for stamp in (10, 20, 30):
        references.put(stamp, (Q * stamp, DQ))
    assert references.due(15) is None
    assert_allclose(references.due(20)[0], Q * 20, rtol=0.0, atol=0.0)
    references.answered(20)
    # Answered once; the older reference is gone with it, the newer one stays.
    assert references.due(20) is None and references.due(10) is None
    assert_allclose(references.due(30)[0], Q * 30, rtol=0.0, atol=0.0)
    references.put(20, (Q, DQ))
    assert references.due(20) is None
