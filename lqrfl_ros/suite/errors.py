"""The error a suite run ends with when it cannot complete."""


class SuiteError(RuntimeError):
    """A suite run that could not complete (a node process failed, too few messages)."""
