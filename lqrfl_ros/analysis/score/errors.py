"""The error of a score file or selection that cannot be run."""


class ScoreError(ValueError):
    """A score file or selection that cannot be run; the message says what to fix."""
