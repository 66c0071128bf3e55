"""The job store: one SQLite file (WAL), one lock. It is the source of truth; Dask keeps nothing.

Status moves queued -> running -> succeeded | failed | cancelled (queued -> cancelled too). Every
transition is a guarded UPDATE (``WHERE status IN (...)``), so a late callback of a cancelled or
already finished job changes nothing.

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

import json
import os
import socket
import sqlite3
import threading
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ACTIVE = ("queued", "running")
FINISHED = ("succeeded", "failed", "cancelled")
STATUSES = (*ACTIVE, *FINISHED)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    status TEXT NOT NULL,
    body TEXT NOT NULL,
    key TEXT NOT NULL,
    owner TEXT NOT NULL DEFAULT '',
    progress REAL NOT NULL DEFAULT 0,
    created_at TEXT NOT NULL,
    started_at TEXT,
    finished_at TEXT,
    result TEXT,
    error TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    lease_owner TEXT NOT NULL DEFAULT '',
    lease_expires REAL
);
-- One live job per (owner, key): a failed or cancelled job leaves the index, so the same body can be
-- submitted again and run anew, while the ended record is kept.
DROP INDEX IF EXISTS jobs_key;
CREATE UNIQUE INDEX IF NOT EXISTS jobs_live_key ON jobs (owner, key)
    WHERE status IN ('queued', 'running', 'succeeded');
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status, created_at);
-- A figure is stored drawn (png) or as the data to draw it from (JSON), drawn when first asked for.
CREATE TABLE IF NOT EXISTS figures (
    job_id TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    png BLOB,
    data TEXT,
    PRIMARY KEY (job_id, name)
);
-- The number of queued and running jobs, kept by triggers, so that the queue-limit check of every
-- submission reads one row instead of counting the active jobs (O(1) however long the queue). It is
-- recounted at every opening (one statement, after the triggers exist: exact, and self-healing).
CREATE TABLE IF NOT EXISTS counts (name TEXT PRIMARY KEY, n INTEGER NOT NULL);
CREATE TRIGGER IF NOT EXISTS jobs_active_insert AFTER INSERT ON jobs
    WHEN NEW.status IN ('queued', 'running')
    BEGIN UPDATE counts SET n = n + 1 WHERE name = 'active'; END;
CREATE TRIGGER IF NOT EXISTS jobs_active_delete AFTER DELETE ON jobs
    WHEN OLD.status IN ('queued', 'running')
    BEGIN UPDATE counts SET n = n - 1 WHERE name = 'active'; END;
CREATE TRIGGER IF NOT EXISTS jobs_active_update AFTER UPDATE OF status ON jobs
    WHEN (OLD.status IN ('queued', 'running')) != (NEW.status IN ('queued', 'running'))
    BEGIN UPDATE counts
        SET n = n + (NEW.status IN ('queued', 'running')) - (OLD.status IN ('queued', 'running'))
        WHERE name = 'active'; END;
INSERT OR REPLACE INTO counts (name, n)
    VALUES ('active', (SELECT count(*) FROM jobs WHERE status IN ('queued', 'running')));
-- The service processes on this store (one row each while it runs): who may hold leases, and where.
CREATE TABLE IF NOT EXISTS servers (
    id TEXT PRIMARY KEY,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    pid_started REAL,
    started_at TEXT NOT NULL,
    seen_at REAL NOT NULL
);
"""
# Columns added since the first release: an older store gets them (ALTER TABLE) when it is opened.
_ADDED_COLUMNS = {
    "lease_owner": "TEXT NOT NULL DEFAULT ''",
    "lease_expires": "REAL",
}
# No index on lease_owner: the lease queries look at queued and running jobs only, which the status
# index finds, and every index is pages more to write per claim (a nearly full disk feels them).
LIVE = "status IN ('queued', 'running', 'succeeded')"
# The live job of an owner with a key: what a resubmission of its body answers.
LIVE_BY_KEY = f"SELECT * FROM jobs WHERE owner = ? AND key = ? AND {LIVE}"


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _lease_guard(server: str | None) -> tuple[str, tuple]:
    """The WHERE clause (and its argument) that limits a write to the jobs ``server`` holds; none
    for None."""
    return ("AND lease_owner = ?", (server,)) if server is not None else ("", ())


def _row(row: sqlite3.Row | None) -> dict | None:
    if row is None:
        return None
    job = dict(row)
    job["body"] = json.loads(job["body"])
    job["result"] = json.loads(job["result"]) if job["result"] is not None else None
    return job


class JobStore:
    """Jobs in SQLite. Methods are thread-safe: the writes and most reads share one connection behind
    one lock; :meth:`get` has a read connection of its own (WAL: it never waits for a writer), so the
    service can answer a status read on its event loop without a thread hop."""

    def __init__(self, path: str | Path):
        """Open (or create) the store. An existing store that cannot be written (a read-only file
        system) is opened read-only: reads work, every write raises sqlite3.OperationalError."""
        self.path = Path(path)
        self._lock = threading.Lock()
        self.read_only = False
        self._new_lease: tuple[str, float] | None = None  # see lease_new_jobs
        try:
            self._db = self._open_writable()
        except sqlite3.OperationalError:
            if not self.path.exists():
                raise
            self._db = sqlite3.connect(
                f"file:{self.path.resolve()}?mode=ro&immutable=1", uri=True, check_same_thread=False
            )
            self._db.row_factory = sqlite3.Row
            self.read_only = True
        # A read-only store has one connection: its reads share the one lock.
        self._read_lock = self._lock if self.read_only else threading.Lock()
        self._reader = self._db if self.read_only else self._open_reader()

    def _open_reader(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, check_same_thread=False, timeout=30)
        db.row_factory = sqlite3.Row
        return db

    def _open_writable(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, check_same_thread=False, timeout=30)
        db.row_factory = sqlite3.Row
        try:
            with self._lock:
                db.execute("PRAGMA journal_mode=WAL")
                db.execute("PRAGMA synchronous=NORMAL")
                db.execute("PRAGMA foreign_keys=ON")
                db.executescript(_SCHEMA)
                have = {r[1] for r in db.execute("PRAGMA table_info(jobs)")}
                for name, decl in _ADDED_COLUMNS.items():
                    if name not in have:
                        db.execute(f"ALTER TABLE jobs ADD COLUMN {name} {decl}")
                db.execute("CREATE TABLE IF NOT EXISTS _probe (x)")  # fails at once if it cannot write
                db.execute("DROP TABLE _probe")
        except sqlite3.Error:
            db.close()
            raise
        return db

    def close(self) -> None:
        if self._reader is not self._db:
            with self._read_lock:
                self._reader.close()
        with self._lock:
            self._db.close()

    def _update(self, sql: str, args: tuple) -> bool:
        with self._lock, self._db:
            return self._db.execute(sql, args).rowcount > 0

    # -- reads -------------------------------------------------------------------------------------
    def get(self, job_id: str, owner: str = "") -> dict | None:
        with self._read_lock:
            cur = self._reader.execute("SELECT * FROM jobs WHERE id = ? AND owner = ?", (job_id, owner))
            return _row(cur.fetchone())

    def list(
        self, status: str | None = None, limit: int = 50, offset: int = 0, owner: str = ""
    ) -> tuple[list[dict], int]:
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
            return [_row(r) for r in cur.fetchall()], total

    def status_of(self, job_id: str) -> str | None:
        """The status of job ``job_id`` whoever owns it (None if there is no such job)."""
        with self._lock:
            row = self._db.execute("SELECT status FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else row[0]

    def count_active(self) -> int:
        """Queued and running jobs: the row the triggers keep (on the read connection, so it never
        waits for a write), or a count on a read-only store older than that row."""
        with self._read_lock:
            try:
                row = self._reader.execute("SELECT n FROM counts WHERE name = 'active'").fetchone()
            except sqlite3.OperationalError:  # no such table: a read-only store of an older version
                row = None
            if row is not None:
                return row[0]
            q = "SELECT count(*) FROM jobs WHERE status IN (?, ?)"
            return self._reader.execute(q, ACTIVE).fetchone()[0]

    def unfinished(self) -> list[dict]:
        """Jobs left queued or running (oldest first): what a restart must resubmit."""
        with self._lock:
            q = "SELECT * FROM jobs WHERE status IN (?, ?) ORDER BY created_at, id"
            return [_row(r) for r in self._db.execute(q, ACTIVE).fetchall()]

    # -- writes ------------------------------------------------------------------------------------
    def lease_new_jobs(self, server: str | None, lease: float = 30.0) -> None:
        """Jobs created from here on through this store are created claimed by ``server`` (its lease
        of ``lease`` s taken, one attempt counted) in the same INSERT: a server runs what is submitted
        to it, no other server can claim such a job in between, and claiming costs no second write
        (pages a nearly full disk feels). None: created unclaimed, for any server to claim."""
        self._new_lease = None if server is None else (server, float(lease))

    def create(
        self, kind: str, body: dict, key: str, owner: str = "", max_active: int | None = None
    ) -> tuple[dict | None, bool]:
        """Insert a queued job (claimed by the server of :meth:`lease_new_jobs`, if one was set), or
        return the live (queued, running or succeeded) one with the same key: (job, created). With
        ``max_active``, only while fewer jobs are queued or running, checked by the INSERT itself
        (atomic, and no query of its own): (None, False) if there are that many already and no live
        job has this key."""
        return self.create_many([(kind, body, key, owner)], max_active)[0]

    def create_many(
        self, jobs: list[tuple[str, dict, str, str]], max_active: int | None = None
    ) -> list[tuple[dict | None, bool]]:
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
        made: list[tuple | sqlite3.Row | None] = []  # per job: the values inserted, or the live row
        with self._lock, self._db:
            for (kind, _, key, owner), text in zip(jobs, texts, strict=True):
                values = (uuid.uuid4().hex, kind, text, key, owner, _now(), server, expires, attempts)
                if self._db.execute(insert, (*values, max_active, max_active)).rowcount:
                    made.append(values)
                else:  # a live job has this key (answer it), or the queue is full (None)
                    made.append(self._db.execute(LIVE_BY_KEY, (owner, key)).fetchone())
        return [(self._created(m), True) if isinstance(m, tuple) else (_row(m), False) for m in made]

    @staticmethod
    def _created(values: tuple) -> dict:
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

    def find(self, key: str, owner: str = "") -> dict | None:
        """The live job with this key, if any (failed and cancelled ones do not answer a resubmission)."""
        with self._lock:
            cur = self._db.execute(LIVE_BY_KEY, (owner, key))
            return _row(cur.fetchone())

    def figure(self, job_id: str, name: str, owner: str = "") -> bytes | dict | None:
        """The figure's PNG bytes, or the data to draw it from (a dict) if it is not drawn yet."""
        with self._lock:
            cur = self._db.execute(
                "SELECT f.png, f.data FROM figures f JOIN jobs j ON j.id = f.job_id "
                "WHERE f.job_id = ? AND f.name = ? AND j.owner = ?",
                (job_id, name, owner),
            )
            row = cur.fetchone()
        if row is None:
            return None
        return bytes(row[0]) if row[0] is not None else json.loads(row[1])

    def save_drawn_figure(self, job_id: str, name: str, png: bytes) -> None:
        """Keep a figure drawn from its data, so that it is drawn once."""
        self._update(
            "UPDATE figures SET png = ?, data = NULL WHERE job_id = ? AND name = ?", (png, job_id, name)
        )

    def figure_names(self, job_id: str) -> list[str]:
        with self._lock:
            cur = self._db.execute("SELECT name FROM figures WHERE job_id = ? ORDER BY name", (job_id,))
            return [r[0] for r in cur.fetchall() if not r[0].startswith("_")]  # _: data, not figures

    def integrity_check(self) -> str:
        """SQLite's own check of the file: 'ok' or the first problems found."""
        with self._lock:
            return "; ".join(r[0] for r in self._db.execute("PRAGMA integrity_check").fetchall())

    # -- ownership (leases) ------------------------------------------------------------------------
    def register_server(self, server: str) -> None:
        """Record this process as server ``server`` (its host, pid and the pid's start time, so that a
        server on the same host can tell that it has died: :meth:`dead_servers`)."""
        pid = os.getpid()
        self._update(
            "INSERT OR REPLACE INTO servers (id, host, pid, pid_started, started_at, seen_at) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (server, socket.gethostname(), pid, _process_started(pid), _now(), time.time()),
        )

    def unregister_server(self, server: str) -> None:
        """A clean shutdown: release the server's leases (its unfinished jobs are claimable at once by
        any server, and rerun) and forget the server."""
        with self._lock, self._db:
            self._db.execute(
                "UPDATE jobs SET lease_owner = '', lease_expires = NULL "
                "WHERE lease_owner = ? AND status IN ('queued', 'running')",
                (server,),
            )
            self._db.execute("DELETE FROM servers WHERE id = ?", (server,))

    def servers(self) -> list[dict]:
        """The servers registered on this store (each with host, pid, pid_started, seen_at)."""
        with self._lock:
            return [dict(r) for r in self._db.execute("SELECT * FROM servers ORDER BY started_at")]

    def dead_servers(self, forget_after: float = 3600.0) -> list[str]:
        """Ids of registered servers known to be dead: on this host (same hostname) with no process of
        their pid, or with a process of that pid started at another time (the pid was reused). A server
        on another host is never known dead: its jobs wait for their leases to expire. (Containers that
        share a store need distinct hostnames: a server in another PID namespace of the same hostname
        would look dead, and lose its jobs to a takeover.) Rows of servers not seen for
        ``forget_after`` s are deleted (their leases have long expired)."""
        host, dead = socket.gethostname(), []
        for srv in self.servers():
            if (
                srv["host"] == host
                and srv["pid"] != os.getpid()
                and not _alive(srv["pid"], srv["pid_started"])
            ):
                dead.append(srv["id"])
        self._update("DELETE FROM servers WHERE seen_at < ?", (time.time() - forget_after,))
        return dead

    def claimable(self, server: str, dead: tuple[str, ...] | list[str] = ()) -> list[dict]:
        """Queued or running jobs (oldest first) that ``server`` may claim: with no lease, an expired
        lease, or a lease held by one of the ``dead`` servers; never its own."""
        where, args = self._claimable_where(server, dead)
        with self._lock:
            q = f"SELECT * FROM jobs WHERE {where} ORDER BY created_at, id"
            return [_row(r) for r in self._db.execute(q, args).fetchall()]

    @staticmethod
    def _claimable_where(server: str, dead) -> tuple[str, list]:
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
        dead: tuple[str, ...] | list[str] = (),
    ) -> dict | None:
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
                    (_now(), job_id, max_attempts, *args),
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
        return _row(row)

    def held(self, ids: list[str], server: str) -> list[dict]:
        """Those of the jobs ``ids`` that are queued and leased to ``server`` (oldest first): the jobs
        created claimed by it, which it has yet to run."""
        marks = ", ".join("?" * len(ids))
        with self._lock:
            q = (
                f"SELECT * FROM jobs WHERE id IN ({marks}) AND lease_owner = ? AND status = 'queued' "
                "ORDER BY created_at, id"
            )
            return [_row(r) for r in self._db.execute(q, (*ids, server)).fetchall()]

    def renew(self, server: str, lease: float) -> set[str]:
        """The heartbeat: extend ``server``'s leases of queued and running jobs to ``lease`` s from now
        and note the server as seen. Returns the ids of the jobs it still holds (a job cancelled,
        finished or taken over elsewhere is not among them)."""
        now = time.time()
        with self._lock, self._db:
            self._db.execute("UPDATE servers SET seen_at = ? WHERE id = ?", (now, server))
            self._db.execute(
                "UPDATE jobs SET lease_expires = ? WHERE lease_owner = ? AND status IN ('queued', 'running')",
                (now + lease, server),
            )
            cur = self._db.execute(
                "SELECT id FROM jobs WHERE lease_owner = ? AND status IN ('queued', 'running')", (server,)
            )
            return {r[0] for r in cur.fetchall()}

    def mark_progress(self, job_id: str, progress: float, server: str | None = None) -> bool:
        """A queued or running job's progress, raised (never lowered), the job marked running (with
        started_at) if it was queued: one write per progress event. With ``server``, only while it
        holds the job's lease."""
        p = min(max(float(progress), 0.0), 1.0)
        guard, args = _lease_guard(server)
        return self._update(
            "UPDATE jobs SET started_at = CASE WHEN status = 'queued' THEN ? ELSE started_at END, "
            "status = 'running', progress = max(progress, ?) "
            f"WHERE id = ? AND status IN ('queued', 'running') {guard}",
            (_now(), p, job_id, *args),
        )

    def requeue(self, job_id: str) -> bool:
        """running -> queued, its lease released (claimable at once)."""
        return self._update(
            "UPDATE jobs SET status = 'queued', progress = 0, lease_owner = '', lease_expires = NULL "
            "WHERE id = ? AND status = 'running'",
            (job_id,),
        )

    def attach_partial(
        self,
        job_id: str,
        result: dict,
        figures: dict[str, bytes | dict] | None = None,
        server: str | None = None,
    ) -> bool:
        """Give a cancelled job that has no result yet the cases that had finished (``result``) and its
        figures, e.g. when it was cancelled through another server than the one running it (with
        ``server``: only if it held the job's lease). False if the job is not cancelled or has a result."""
        guard, args = _lease_guard(server)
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
                self._insert_figures(job_id, figures)
        return done

    def add_figures(self, job_id: str, figures: dict[str, bytes | dict]) -> None:
        """Add (or replace) figures of an ended job, e.g. those drawn after a cancellation."""
        with self._lock, self._db:
            if self._db.execute("SELECT 1 FROM jobs WHERE id = ?", (job_id,)).fetchone():
                self._insert_figures(job_id, figures)

    def _insert_figures(self, job_id: str, figures: dict[str, bytes | dict]) -> None:
        self._db.executemany(
            "INSERT OR REPLACE INTO figures (job_id, name, png, data) VALUES (?, ?, ?, ?)",
            [
                (job_id, name, f, None) if isinstance(f, bytes) else (job_id, name, None, json.dumps(f))
                for name, f in figures.items()
            ],
        )

    def finish(
        self,
        job_id: str,
        status: str,
        result: Any = None,
        error: str | None = None,
        figures: dict[str, bytes | dict] | None = None,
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
        now = _now()
        args = (
            status,
            now,
            None if status == "cancelled" else now,
            None if result is None else json.dumps(result, allow_nan=False),
            error,
            status,
            job_id,
        )
        guard, more = _lease_guard(server)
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
                self._insert_figures(job_id, figures)
        return done

    def delete(self, job_id: str, owner: str = "") -> bool:
        """Remove a finished job (its key is free again); False if absent or not finished."""
        return self._update(
            "DELETE FROM jobs WHERE id = ? AND owner = ? AND status IN (?, ?, ?)", (job_id, owner, *FINISHED)
        )


def _process_started(pid: int) -> float | None:
    """When process ``pid`` started (s since the epoch), None if that cannot be told (no psutil)."""
    try:
        import psutil

        return psutil.Process(pid).create_time()
    except Exception:  # noqa: BLE001 - psutil missing, or no such process: liveness falls back to the pid
        return None


def _alive(pid: int, started: float | None) -> bool:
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
