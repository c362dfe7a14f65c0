"""What the machine offers a run: the CPUs this process may use."""

import os


def cores():
    """The CPUs this process may run on (the default workers of the clearance check and of
    a time-budgeted optimisation), int >= 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # (not Linux)
        return max(1, os.cpu_count() or 1)
