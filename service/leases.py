"""Job leases in the store: which server runs a job. A server claims a job (one guarded UPDATE, so
that of several servers claiming it exactly one wins, and only then is an attempt counted), renews
the leases it holds with every heartbeat, and reads the jobs it was created holding.

A job whose lease has expired, or whose holder is known to be dead (:meth:`.servers.ServerRegistry.
dead_servers`), is claimable again; so is a job with no lease (``lease_owner`` empty: created and not
yet claimed, released at a clean shutdown, or left by a version of the service without leases).
Lease times are wall-clock times: servers on different machines must have clocks that agree to well
within a lease.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from .db import Database, now
from .rows import JobRow, job_row, job_row_or_none


class JobLeases(Database):
    """The lease columns of ``jobs`` (lease_owner, lease_expires, attempts)."""

    def claimable(self, server: str, dead: Sequence[str] = ()) -> list[JobRow]:
        """Queued or running jobs (oldest first) that ``server`` may claim: with no lease, an expired
        lease, or a lease held by one of the ``dead`` servers; never its own."""
        where, args = self._claimable_where(server, dead)
        with self._lock:
            q = f"SELECT * FROM jobs WHERE {where} ORDER BY created_at, id"
            return [job_row(r) for r in self._db.execute(q, args).fetchall()]

    @staticmethod
    def _claimable_where(server: str, dead: Sequence[str]) -> tuple[str, list[str | float]]:
        marks = ", ".join("?" * len(dead))
        where = (
            "status IN ('queued', 'running') AND lease_owner != ? AND (lease_owner = '' "
            "OR lease_expires IS NULL OR lease_expires < ?"
            + (f" OR lease_owner IN ({marks})" if dead else "")
            + ")"
        )
        return where, [server, time.time(), *dead]

    def claim(
        self,
        job_id: str,
        server: str,
        lease: float,
        max_attempts: int | None = None,
        dead: Sequence[str] = (),
    ) -> JobRow | None:
        """Take the lease of job ``job_id`` for ``lease`` s if it is claimable (see :meth:`claimable`):
        an UPDATE guarded by that condition (checked again by SQLite as it writes), so that of several
        servers exactly one gets it. Claiming counts an attempt; a job
        that was running (its server died or let its lease expire) goes back to queued, progress 0.
        A job that was running and has had ``max_attempts`` attempts is not claimed but failed with the
        reason. Returns the job as it now is (queued and leased to ``server``, or failed), or None if it
        was not claimable (another server has it, or it has finished)."""
        where, args = self._claimable_where(server, dead)
        with self._lock, self._db:
            if max_attempts is not None:
                gave_up = self._db.execute(
                    "UPDATE jobs SET status = 'failed', finished_at = ?, lease_expires = NULL, "
                    "error = 'gave up after ' || attempts || ' attempts (its server stopped while it ran)' "
                    f"WHERE id = ? AND status = 'running' AND attempts >= ? AND {where}",
                    (now(), job_id, max_attempts, *args),
                ).rowcount
            else:
                gave_up = 0
            if not gave_up:
                # A queued job's status is left unassigned: assigning it would rewrite the status
                # indexes too (more pages written per job, which a nearly full disk feels).
                claimed = (
                    self._db.execute(
                        "UPDATE jobs SET lease_owner = ?, lease_expires = ?, attempts = attempts + 1 "
                        f"WHERE id = ? AND status = 'queued' AND {where}",
                        (server, time.time() + lease, job_id, *args),
                    ).rowcount
                    or self._db.execute(
                        "UPDATE jobs SET lease_owner = ?, lease_expires = ?, attempts = attempts + 1, "
                        f"status = 'queued', progress = 0 WHERE id = ? AND status = 'running' AND {where}",
                        (server, time.time() + lease, job_id, *args),
                    ).rowcount
                )
                if not claimed:
                    return None
            row = self._db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return job_row_or_none(row)

    def held(self, ids: Sequence[str], server: str) -> list[JobRow]:
        """Those of the jobs ``ids`` that are queued and leased to ``server`` (oldest first): the jobs
        created claimed by it, which it has yet to run."""
        marks = ", ".join("?" * len(ids))
        with self._lock:
            q = (
                f"SELECT * FROM jobs WHERE id IN ({marks}) AND lease_owner = ? AND status = 'queued' "
                "ORDER BY created_at, id"
            )
            return [job_row(r) for r in self._db.execute(q, (*ids, server)).fetchall()]

    def renew(self, server: str, lease: float) -> set[str]:
        """The heartbeat: extend ``server``'s leases of queued and running jobs to ``lease`` s from now
        and note the server as seen. Returns the ids of the jobs it still holds (a job cancelled,
        finished or taken over elsewhere is not among them)."""
        at = time.time()
        with self._lock, self._db:
            self._db.execute("UPDATE servers SET seen_at = ? WHERE id = ?", (at, server))
            self._db.execute(
                "UPDATE jobs SET lease_expires = ? WHERE lease_owner = ? AND status IN ('queued', 'running')",
                (at + lease, server),
            )
            cur = self._db.execute(
                "SELECT id FROM jobs WHERE lease_owner = ? AND status IN ('queued', 'running')", (server,)
            )
            return {r[0] for r in cur.fetchall()}
