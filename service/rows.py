"""What the job store's repositories return: one TypedDict per kind of row (a job, a server), the
job statuses, and the decoding of a job row (its body and result are stored as JSON text).

Rows are plain dicts, so ``job["status"]`` reads as before; the TypedDicts tell a type checker which
keys a row has and what they hold.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Mapping
from typing import Any, TypedDict, cast

KINDS = ("simulation", "sweep")
ACTIVE = ("queued", "running")
FINISHED = ("succeeded", "failed", "cancelled")
STATUSES = (*ACTIVE, *FINISHED)

# A figure as stored: its PNG bytes, or the data to draw it from (drawn when first asked for).
FigureData = bytes | dict[str, Any]
Figures = Mapping[str, FigureData]


class JobRow(TypedDict):
    """A row of ``jobs``, its body and result decoded. Times are ISO 8601 in UTC (``lease_expires``:
    seconds since the epoch)."""

    id: str
    kind: str
    status: str
    body: dict[str, Any]
    key: str
    owner: str
    progress: float
    created_at: str
    started_at: str | None
    finished_at: str | None
    result: Any  # a simulation's or a sweep's result (a dict) once it has ended; None before
    error: str | None
    attempts: int
    lease_owner: str  # '' while no server holds the job
    lease_expires: float | None


class ServerRow(TypedDict):
    """A row of ``servers``: a service process on this store."""

    id: str
    host: str
    pid: int
    pid_started: float | None  # when the process started (s since the epoch), if it can be told
    started_at: str
    seen_at: float  # its last heartbeat (s since the epoch)


def job_row(row: sqlite3.Row) -> JobRow:
    """The JobRow of a row of ``SELECT * FROM jobs``."""
    job: dict[str, Any] = dict(row)
    job["body"] = json.loads(job["body"])
    job["result"] = json.loads(job["result"]) if job["result"] is not None else None
    return cast(JobRow, job)  # the columns of ``jobs``, by name


def job_row_or_none(row: sqlite3.Row | None) -> JobRow | None:
    return None if row is None else job_row(row)


def server_row(row: sqlite3.Row) -> ServerRow:
    return cast(ServerRow, dict(row))  # the columns of ``servers``, by name
