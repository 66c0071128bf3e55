"""The CPU priority of the embedded Dask workers (no Dask here: the worker plugin and the sweep runner
both use it).

Embedded workers run at niceness +WORKER_NICENESS (an os.nice increment), below the process that
started them: the service's API and a user's shell stay responsive while every core computes cases.
"""

from __future__ import annotations

import os

WORKER_NICENESS = 10


def lower_priority(niceness: int = WORKER_NICENESS) -> None:
    """Raise the calling process's niceness by ``niceness`` (no-op where the OS has no os.nice)."""
    try:
        os.nice(niceness)
    except (AttributeError, OSError):  # Windows; a niceness already at its maximum
        pass
