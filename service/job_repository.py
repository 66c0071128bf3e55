"""The jobs of the store: reading them, creating them (in batches, with the queue limit), and every
status transition but a claim (progress, finishing, cancelling, requeueing, deleting).

Status moves queued -> running -> succeeded | failed | cancelled (queued -> cancelled too). Every
transition is a guarded UPDATE (``WHERE status IN (...)``), so a late callback of a cancelled or
already finished job changes nothing; with a ``server``, a write is guarded by that server's lease
too (only the lease holder writes a result).
"""

from __future__ import annotations

import json
import sqlite3
import time
import uuid
from collections.abc import Sequence
from typing import Any

from .db import Database, now
from .figure_store import insert_figures
from .rows import ACTIVE, FINISHED, Figures, JobRow, job_row, job_row_or_none

# No index on lease_owner: the lease queries look at queued and running jobs only, which the status
# index finds, and every index is pages more to write per claim (a nearly full disk feels them).
LIVE = "status IN ('queued', 'running', 'succeeded')"
# The live job of an owner with a key: what a resubmission of its body answers.
LIVE_BY_KEY = f"SELECT * FROM jobs WHERE owner = ? AND key = ? AND {LIVE}"

# What create_many takes per job, and what it answers: (kind, body, key, owner); (job, created).
NewJob = tuple[str, dict[str, Any], str, str]
Created = tuple[JobRow | None, bool]
# Lists of rows, named here: in the class's signatures `list` is its method (JobRepository.list).
JobRows = list[JobRow]
CreatedRows = list[Created]
# The values of one INSERT of create_many, in the order of its columns.
_Inserted = tuple[str, str, str, str, str, str, str, float | None, int]


def lease_guard(server: str | None) -> tuple[str, tuple[str, ...]]:
    """The WHERE clause (and its argument) that limits a write to the jobs ``server`` holds; none
    for None."""
    return ("AND lease_owner = ?", (server,)) if server is not None else ("", ())


class JobRepository(Database):
    """The ``jobs`` table. :meth:`get` reads on the read connection (it never waits for a writer, so
    the service answers a status read on its event loop); the rest on the write connection."""

    _new_lease: tuple[str, float] | None = None  # see lease_new_jobs

    # -- reads -------------------------------------------------------------------------------------
    def get(self, job_id: str, owner: str = "") -> JobRow | None:
        with self._read_lock:
            cur = self._reader.execute("SELECT * FROM jobs WHERE id = ? AND owner = ?", (job_id, owner))
            return job_row_or_none(cur.fetchone())

    def list(
        self, status: str | None = None, limit: int = 50, offset: int = 0, owner: str = ""
    ) -> tuple[JobRows, int]:
        """(jobs newest first, total matching)."""
        where, args = "owner = ?", [owner]
        if status is not None:
            where += " AND status = ?"
            args.append(status)
        with self._lock:
            total = self._db.execute(f"SELECT count(*) FROM jobs WHERE {where}", args).fetchone()[0]
            cur = self._db.execute(
                f"SELECT * FROM jobs WHERE {where} ORDER BY created_at DESC, id LIMIT ? OFFSET ?",
                (*args, limit, offset),
            )
            return [job_row(r) for r in cur.fetchall()], total

    def status_of(self, job_id: str) -> str | None:
        """The status of job ``job_id`` whoever owns it (None if there is no such job)."""
        with self._lock:
            row = self._db.execute("SELECT status FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else str(row[0])

    def count_active(self) -> int:
        """Queued and running jobs: the row the triggers keep (on the read connection, so it never
        waits for a write), or a count on a read-only store older than that row."""
        with self._read_lock:
            try:
                row = self._reader.execute("SELECT n FROM counts WHERE name = 'active'").fetchone()
            except sqlite3.OperationalError:  # no such table: a read-only store of an older version
                row = None
            if row is not None:
                return int(row[0])
            q = "SELECT count(*) FROM jobs WHERE status IN (?, ?)"
            return int(self._reader.execute(q, ACTIVE).fetchone()[0])

    def unfinished(self) -> JobRows:
        """Jobs left queued or running (oldest first): what a restart must resubmit."""
        with self._lock:
            q = "SELECT * FROM jobs WHERE status IN (?, ?) ORDER BY created_at, id"
            return [job_row(r) for r in self._db.execute(q, ACTIVE).fetchall()]

    def find(self, key: str, owner: str = "") -> JobRow | None:
        """The live job with this key, if any (failed and cancelled ones do not answer a resubmission)."""
        with self._lock:
            cur = self._db.execute(LIVE_BY_KEY, (owner, key))
            return job_row_or_none(cur.fetchone())

    # -- creating ----------------------------------------------------------------------------------
    def lease_new_jobs(self, server: str | None, lease: float = 30.0) -> None:
        """Jobs created from here on through this store are created claimed by ``server`` (its lease
        of ``lease`` s taken, one attempt counted) in the same INSERT: a server runs what is submitted
        to it, no other server can claim such a job in between, and claiming costs no second write
        (pages a nearly full disk feels). None: created unclaimed, for any server to claim."""
        self._new_lease = None if server is None else (server, float(lease))

    def create(
        self, kind: str, body: dict[str, Any], key: str, owner: str = "", max_active: int | None = None
    ) -> Created:
        """Insert a queued job (claimed by the server of :meth:`lease_new_jobs`, if one was set), or
        return the live (queued, running or succeeded) one with the same key: (job, created). With
        ``max_active``, only while fewer jobs are queued or running, checked by the INSERT itself
        (atomic, and no query of its own): (None, False) if there are that many already and no live
        job has this key."""
        return self.create_many([(kind, body, key, owner)], max_active)[0]

    def create_many(self, jobs: Sequence[NewJob], max_active: int | None = None) -> CreatedRows:
        """:meth:`create` for each (kind, body, key, owner) of ``jobs``, in order, in one transaction:
        the write lock is taken once for them all (what a burst of submissions waits for, while the
        runner writes results, is that lock). Each INSERT checks the queue limit as the ones before
        it have left it, and a body given twice is created once (the second answers the first). All
        or none: if the transaction fails, no job of ``jobs`` is created."""
        server, expires, attempts = "", None, 0
        if self._new_lease is not None:
            server, expires, attempts = self._new_lease[0], time.time() + self._new_lease[1], 1
        columns = "id, kind, status, body, key, owner, created_at, lease_owner, lease_expires, attempts"
        insert = (
            f"INSERT OR IGNORE INTO jobs ({columns}) SELECT ?, ?, 'queued', ?, ?, ?, ?, ?, ?, ? "
            "WHERE ? IS NULL OR (SELECT n FROM counts WHERE name = 'active') < ?"
        )
        texts = [json.dumps(body, allow_nan=False) for _, body, _, _ in jobs]  # before the lock
        made: list[_Inserted | sqlite3.Row | None] = []  # per job: the values inserted, or the live row
        with self._lock, self._db:
            for (kind, _, key, owner), text in zip(jobs, texts, strict=True):
                values = (uuid.uuid4().hex, kind, text, key, owner, now(), server, expires, attempts)
                if self._db.execute(insert, (*values, max_active, max_active)).rowcount:
                    made.append(values)
                else:  # a live job has this key (answer it), or the queue is full (None)
                    made.append(self._db.execute(LIVE_BY_KEY, (owner, key)).fetchone())
        return [
            (self._created(m), True) if isinstance(m, tuple) else (job_row_or_none(m), False) for m in made
        ]

    @staticmethod
    def _created(values: _Inserted) -> JobRow:
        """A created job from the values inserted (no read back), the columns' defaults spelt out."""
        job_id, kind, text, key, owner, created_at, server, expires, attempts = values
        return {
            "id": job_id,
            "kind": kind,
            "status": "queued",
            "body": json.loads(text),
            "key": key,
            "owner": owner,
            "progress": 0.0,
            "created_at": created_at,
            "started_at": None,
            "finished_at": None,
            "result": None,
            "error": None,
            "attempts": attempts,
            "lease_owner": server,
            "lease_expires": expires,
        }

    # -- transitions -------------------------------------------------------------------------------
    def mark_progress(self, job_id: str, progress: float, server: str | None = None) -> bool:
        """A queued or running job's progress, raised (never lowered), the job marked running (with
        started_at) if it was queued: one write per progress event. With ``server``, only while it
        holds the job's lease."""
        p = min(max(float(progress), 0.0), 1.0)
        guard, args = lease_guard(server)
        return self._update(
            "UPDATE jobs SET started_at = CASE WHEN status = 'queued' THEN ? ELSE started_at END, "
            "status = 'running', progress = max(progress, ?) "
            f"WHERE id = ? AND status IN ('queued', 'running') {guard}",
            (now(), p, job_id, *args),
        )

    def requeue(self, job_id: str) -> bool:
        """running -> queued, its lease released (claimable at once)."""
        return self._update(
            "UPDATE jobs SET status = 'queued', progress = 0, lease_owner = '', lease_expires = NULL "
            "WHERE id = ? AND status = 'running'",
            (job_id,),
        )

    def attach_partial(
        self, job_id: str, result: dict[str, Any], figures: Figures | None = None, server: str | None = None
    ) -> bool:
        """Give a cancelled job that has no result yet the cases that had finished (``result``) and its
        figures, e.g. when it was cancelled through another server than the one running it (with
        ``server``: only if it held the job's lease). False if the job is not cancelled or has a result."""
        guard, args = lease_guard(server)
        with self._lock, self._db:
            done = (
                self._db.execute(
                    "UPDATE jobs SET result = ? "
                    f"WHERE id = ? AND status = 'cancelled' AND result IS NULL {guard}",
                    (json.dumps(result, allow_nan=False), job_id, *args),
                ).rowcount
                > 0
            )
            if done and figures:
                insert_figures(self._db, job_id, figures)
        return done

    def finish(
        self,
        job_id: str,
        status: str,
        result: Any = None,
        error: str | None = None,
        figures: Figures | None = None,
        server: str | None = None,
    ) -> bool:
        """queued/running -> succeeded | failed | cancelled, with the job's figures (name -> PNG bytes,
        or the data to draw it from) in the same transaction; False if it had finished already. With
        ``server``: only while that server holds the job's lease (a server that lost its lease to a
        takeover writes nothing); without it (a cancellation), whoever holds it. A job that succeeds or
        fails before its first progress event was written gets its started_at now too (a cancelled
        one that never ran keeps none)."""
        if status not in FINISHED:
            raise ValueError(f"status {status!r}: allowed {', '.join(FINISHED)}")
        at = now()
        args = (
            status,
            at,
            None if status == "cancelled" else at,
            None if result is None else json.dumps(result, allow_nan=False),
            error,
            status,
            job_id,
        )
        guard, more = lease_guard(server)
        with self._lock, self._db:
            done = (
                self._db.execute(
                    "UPDATE jobs SET status = ?, finished_at = ?, started_at = coalesce(started_at, ?), "
                    "result = ?, error = ?, "
                    "progress = CASE WHEN ? = 'succeeded' THEN 1 ELSE progress END, lease_expires = NULL "
                    f"WHERE id = ? AND status IN ('queued', 'running') {guard}",
                    (*args, *more),
                ).rowcount
                > 0
            )
            if done and figures:
                insert_figures(self._db, job_id, figures)
        return done

    def delete(self, job_id: str, owner: str = "") -> bool:
        """Remove a finished job (its key is free again); False if absent or not finished."""
        return self._update(
            "DELETE FROM jobs WHERE id = ? AND owner = ? AND status IN (?, ?, ?)", (job_id, owner, *FINISHED)
        )
