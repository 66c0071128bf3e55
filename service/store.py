"""The job store: one SQLite file (WAL), one lock. It is the source of truth; Dask keeps nothing.

Status moves queued -> running -> succeeded | failed | cancelled (queued -> cancelled too). Every
transition is a guarded UPDATE (``WHERE status IN (...)``), so a late callback of a cancelled or
already finished job changes nothing.
"""

from __future__ import annotations

import json
import sqlite3
import threading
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
    attempts INTEGER NOT NULL DEFAULT 0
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
"""
LIVE = "status IN ('queued', 'running', 'succeeded')"


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _row(row: sqlite3.Row | None) -> dict | None:
    if row is None:
        return None
    job = dict(row)
    job["body"] = json.loads(job["body"])
    job["result"] = json.loads(job["result"]) if job["result"] is not None else None
    return job


class JobStore:
    """Jobs in SQLite. Methods are thread-safe (one connection behind one lock)."""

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

    def _open_writable(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.path, check_same_thread=False, timeout=30)
        db.row_factory = sqlite3.Row
        try:
            with self._lock:
                db.execute("PRAGMA journal_mode=WAL")
                db.execute("PRAGMA synchronous=NORMAL")
                db.execute("PRAGMA foreign_keys=ON")
                db.executescript(_SCHEMA)
                db.execute("CREATE TABLE IF NOT EXISTS _probe (x)")  # fails at once if it cannot write
                db.execute("DROP TABLE _probe")
        except sqlite3.Error:
            db.close()
            raise
        return db

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def _update(self, sql: str, args: tuple) -> bool:
        with self._lock, self._db:
            return self._db.execute(sql, args).rowcount > 0

    # -- reads -------------------------------------------------------------------------------------
    def get(self, job_id: str, owner: str = "") -> dict | None:
        with self._lock:
            cur = self._db.execute("SELECT * FROM jobs WHERE id = ? AND owner = ?", (job_id, owner))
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

    def count_active(self) -> int:
        with self._lock:
            q = "SELECT count(*) FROM jobs WHERE status IN (?, ?)"
            return self._db.execute(q, ACTIVE).fetchone()[0]

    def unfinished(self) -> list[dict]:
        """Jobs left queued or running (oldest first): what a restart must resubmit."""
        with self._lock:
            q = "SELECT * FROM jobs WHERE status IN (?, ?) ORDER BY created_at, id"
            return [_row(r) for r in self._db.execute(q, ACTIVE).fetchall()]

    # -- writes ------------------------------------------------------------------------------------
    def create(self, kind: str, body: dict, key: str, owner: str = "") -> tuple[dict, bool]:
        """Insert a queued job, or return the live (queued, running or succeeded) one with the same key:
        (job, created)."""
        job_id = uuid.uuid4().hex
        with self._lock, self._db:
            cur = self._db.execute(
                "INSERT OR IGNORE INTO jobs (id, kind, status, body, key, owner, created_at) "
                "VALUES (?, ?, 'queued', ?, ?, ?, ?)",
                (job_id, kind, json.dumps(body, allow_nan=False), key, owner, _now()),
            )
            created = cur.rowcount > 0
            row = self._db.execute(
                f"SELECT * FROM jobs WHERE owner = ? AND key = ? AND {LIVE}", (owner, key)
            ).fetchone()
        return _row(row), created

    def find(self, key: str, owner: str = "") -> dict | None:
        """The live job with this key, if any (failed and cancelled ones do not answer a resubmission)."""
        with self._lock:
            cur = self._db.execute(f"SELECT * FROM jobs WHERE owner = ? AND key = ? AND {LIVE}", (owner, key))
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
            return [r[0] for r in cur.fetchall()]

    def integrity_check(self) -> str:
        """SQLite's own check of the file: 'ok' or the first problems found."""
        with self._lock:
            return "; ".join(r[0] for r in self._db.execute("PRAGMA integrity_check").fetchall())

    def mark_running(self, job_id: str) -> bool:
        """queued -> running; counts an attempt."""
        return self._update(
            "UPDATE jobs SET status = 'running', started_at = ?, attempts = attempts + 1 "
            "WHERE id = ? AND status = 'queued'",
            (_now(), job_id),
        )

    def requeue(self, job_id: str) -> bool:
        """running -> queued (a restart found it unfinished)."""
        return self._update(
            "UPDATE jobs SET status = 'queued', progress = 0 WHERE id = ? AND status = 'running'", (job_id,)
        )

    def set_progress(self, job_id: str, progress: float) -> bool:
        p = min(max(float(progress), 0.0), 1.0)
        return self._update(
            "UPDATE jobs SET progress = max(progress, ?) WHERE id = ? AND status = 'running'", (p, job_id)
        )

    def finish(
        self,
        job_id: str,
        status: str,
        result: Any = None,
        error: str | None = None,
        figures: dict[str, bytes | dict] | None = None,
    ) -> bool:
        """queued/running -> succeeded | failed | cancelled, with the job's figures (name -> PNG bytes,
        or the data to draw it from) in the same transaction; False if it had finished already."""
        if status not in FINISHED:
            raise ValueError(f"status {status!r}: allowed {', '.join(FINISHED)}")
        args = (
            status,
            _now(),
            None if result is None else json.dumps(result, allow_nan=False),
            error,
            status,
            job_id,
        )
        with self._lock, self._db:
            done = (
                self._db.execute(
                    "UPDATE jobs SET status = ?, finished_at = ?, result = ?, error = ?, "
                    "progress = CASE WHEN ? = 'succeeded' THEN 1 ELSE progress END "
                    "WHERE id = ? AND status IN ('queued', 'running')",
                    args,
                ).rowcount
                > 0
            )
            if done and figures:
                self._db.executemany(
                    "INSERT OR REPLACE INTO figures (job_id, name, png, data) VALUES (?, ?, ?, ?)",
                    [
                        (job_id, name, f, None)
                        if isinstance(f, bytes)
                        else (job_id, name, None, json.dumps(f))
                        for name, f in figures.items()
                    ],
                )
        return done

    def delete(self, job_id: str, owner: str = "") -> bool:
        """Remove a finished job (its key is free again); False if absent or not finished."""
        return self._update(
            "DELETE FROM jobs WHERE id = ? AND owner = ? AND status IN (?, ?, ?)", (job_id, owner, *FINISHED)
        )
