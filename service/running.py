"""What one runner knows of the jobs it runs now, shared by its rooms: a :class:`Running` per job (its
cases, their Dask futures, what has come back) in :class:`RunnerState`, with the one lock, the Dask
client, the fit and the runner's two flags."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

from .rows import Figures

if TYPE_CHECKING:  # imported by the runner only once it starts (distributed is slow to import)
    from distributed import Client

# A sweep's fit: its cases in, the fit (a FitResult as a dict) out (settings.fit names it).
FitFn = Callable[[list[dict[str, Any]]], dict[str, Any]]


class Outcome(NamedTuple):
    """What a job that has ended is written as."""

    status: str
    result: dict[str, Any] | None
    error: str | None
    figures: Figures


@dataclass
class Running:
    """The futures of one job and what has come back."""

    kind: str
    cases: list[dict[str, Any]]  # {"spec", and for a sweep "study"} per case
    futures: dict[int, Any] = field(default_factory=dict)  # case -> its current Dask future
    results: dict[int, dict[str, Any]] = field(default_factory=dict)
    progress: dict[int, float] = field(default_factory=dict)
    lost: set[int] = field(default_factory=set)  # cases whose tasks the scheduler lost
    resubmits: int = 0
    outcome: Outcome | None = None  # once computed


@dataclass
class RunnerState:
    """The state the rooms of one runner share. ``jobs`` (and each Running in it) is read and changed
    under ``lock`` only; a job is in it while this runner runs it (popped when it is written,
    cancelled or let go, so that a late callback of one of its cases finds nothing)."""

    server_id: str  # this server's name on leases (one per process and start)
    fit: FitFn  # what fits a sweep (read at each fit: the fault tests replace it)
    client: Client | None = None  # the Dask client, once the runner has started
    jobs: dict[str, Running] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    lost: threading.Event = field(default_factory=threading.Event)  # a case's task lost with the scheduler
    closing: threading.Event = field(default_factory=threading.Event)  # the runner is stopping
