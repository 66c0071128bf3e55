"""The job store's SQLite file: its schema, and opening it (WAL, writable, else read-only) with the
connections and the lock that the store's repositories share.

One connection takes the writes and most reads behind one lock; a second connection, of its own
lock, answers the reads that must never wait for a writer (WAL lets it read while one writes). A
store that cannot be written (a read-only file system) has the one read-only connection for both.
"""

from __future__ import annotations

import sqlite3
import threading
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

SCHEMA = """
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
ADDED_COLUMNS = {
    "lease_owner": "TEXT NOT NULL DEFAULT ''",
    "lease_expires": "REAL",
}


def now() -> str:
    """The time now as the store writes it: ISO 8601 in UTC with milliseconds."""
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class Database:
    """The store's file and connections, the base of each repository (jobs, leases, figures, servers):
    they are one object (:class:`.store.JobStore`), so that one transaction may span their tables."""

    def __init__(self, path: str | Path):
        """Open (or create) the store. An existing store that cannot be written (a read-only file
        system) is opened read-only: reads work, every write raises sqlite3.OperationalError."""
        self.path = Path(path)
        self._lock = threading.Lock()
        self.read_only = False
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
                db.executescript(SCHEMA)
                have = {r[1] for r in db.execute("PRAGMA table_info(jobs)")}
                for name, decl in ADDED_COLUMNS.items():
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

    def _update(self, sql: str, args: tuple[Any, ...]) -> bool:
        """One write in a transaction of its own; whether it changed a row."""
        with self._lock, self._db:
            return self._db.execute(sql, args).rowcount > 0

    def integrity_check(self) -> str:
        """SQLite's own check of the file: 'ok' or the first problems found."""
        with self._lock:
            return "; ".join(r[0] for r in self._db.execute("PRAGMA integrity_check").fetchall())
