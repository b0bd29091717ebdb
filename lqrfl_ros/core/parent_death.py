"""Processes that end with their parent: the kernel's parent-death signal (Linux ``prctl``)."""

import ctypes
import os

# <linux/prctl.h>
PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid, signum):
    """
    Have the kernel send ``signum`` to this process when ``parent_pid``, its parent, ends.

    Returns True once set, False (and changes nothing) where ``prctl`` is not available.
    A parent that ended before the request sends nothing, this process being re-parented
    already: the process then exits at once, with status 0.
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signum, 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if os.getppid() != parent_pid:
        # Not SystemExit: in a child just forked (os.register_at_fork) it would be ignored.
        os._exit(0)
    return True
