"""The job store: one SQLite file (WAL), one lock. It is the source of truth; Dask keeps nothing.

:class:`JobStore` is the one object the service opens; its rooms are the repositories it is made
of, one table each over the one file (:mod:`.db`): the jobs (:mod:`.job_repository`: reads, creation,
status transitions), their leases (:mod:`.leases`), their figures (:mod:`.figure_store`) and the
servers (:mod:`.servers`, their liveness on this host in :mod:`.liveness`). They share the store's
connections and lock, so that one transaction may span tables (a job finished with its figures).
Every read returns typed rows (:mod:`.rows`).

Ownership: several service processes may share one store. Each has a server id (a uuid, a row of
``servers``); a job is run by the server that holds its *lease* (``lease_owner``, ``lease_expires``,
seconds since the epoch). :meth:`JobStore.claim` takes a lease with a guarded UPDATE, so of two
servers claiming the same job exactly one wins, and only then is ``attempts`` counted; a job created
through a server's store is created claimed by it (:meth:`JobStore.lease_new_jobs`). The holder
renews its leases (:meth:`JobStore.renew`); a job whose lease has expired, or whose holder is known to
be dead (:meth:`JobStore.dead_servers`: a server on this host whose process is gone), is claimable
again. A job with no lease (``lease_owner`` empty: created and not yet claimed, released at a clean
shutdown, or left by a version of the service without leases) is claimable at once. Lease times are
wall-clock times: servers on different machines must have clocks that agree to well within a lease.
"""

from __future__ import annotations

from .figure_store import FigureStore
from .job_repository import JobRepository
from .leases import JobLeases
from .rows import ACTIVE, FINISHED, STATUSES, JobRow, ServerRow
from .servers import ServerRegistry

__all__ = ["ACTIVE", "FINISHED", "STATUSES", "JobRow", "JobStore", "ServerRow"]


class JobStore(JobRepository, JobLeases, FigureStore, ServerRegistry):
    """Jobs in SQLite. Methods are thread-safe: the writes and most reads share one connection behind
    one lock; :meth:`get` has a read connection of its own (WAL: it never waits for a writer), so the
    service can answer a status read on its event loop without a thread hop."""
