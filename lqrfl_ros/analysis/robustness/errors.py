"""The error of a campaign file or selection that cannot be run."""


class RobustnessError(ValueError):
    """A campaign file or selection that cannot be run; the message says what to fix."""
