"""Whether a process on this host is still the one a server registered (its pid, and the pid's start
time so that a reused pid is told apart): how a server knows that another on its host has died."""

from __future__ import annotations

import os


def process_started(pid: int) -> float | None:
    """When process ``pid`` started (s since the epoch), None if that cannot be told (no psutil)."""
    try:
        import psutil

        return psutil.Process(pid).create_time()
    except Exception:  # noqa: BLE001 - psutil missing, or no such process: liveness falls back to the pid
        return None


def alive(pid: int, started: float | None) -> bool:
    """Whether the process ``pid`` (started at ``started``, if known) still runs on this host. A zombie
    is dead; a pid reused by a later process is not the server (1 s of slack for the clock's
    resolution). Anything that cannot be told counts as alive: its jobs then wait for their leases."""
    try:
        import psutil
    except ImportError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # it exists, owned by another user
            pass
        return True
    try:
        proc = psutil.Process(pid)
        if proc.status() == psutil.STATUS_ZOMBIE:
            return False
        return started is None or abs(proc.create_time() - started) < 1.0
    except psutil.NoSuchProcess:
        return False
    except psutil.Error:
        return True
