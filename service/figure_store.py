"""A job's figures in the store: each drawn (PNG bytes) or kept as the data to draw it from (JSON),
drawn when first asked for. A name starting with _ holds data, not a figure (a simulation's time
series): it is stored and read like one, and never listed."""

from __future__ import annotations

import json
import sqlite3

from .db import Database
from .rows import FigureData, Figures


def insert_figures(db: sqlite3.Connection, job_id: str, figures: Figures) -> None:
    """Add (or replace) figures of job ``job_id`` within the caller's transaction (a job finished and
    its figures are one write)."""
    db.executemany(
        "INSERT OR REPLACE INTO figures (job_id, name, png, data) VALUES (?, ?, ?, ?)",
        [
            (job_id, name, f, None) if isinstance(f, bytes) else (job_id, name, None, json.dumps(f))
            for name, f in figures.items()
        ],
    )


class FigureStore(Database):
    """The ``figures`` table."""

    def figure(self, job_id: str, name: str, owner: str = "") -> FigureData | None:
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

    def figure_names(self, job_id: str, data: bool = False) -> list[str]:
        """The job's figures' names; with ``data``, also those of its stored data (a leading _)."""
        with self._lock:
            cur = self._db.execute("SELECT name FROM figures WHERE job_id = ? ORDER BY name", (job_id,))
            return [r[0] for r in cur.fetchall() if data or not r[0].startswith("_")]  # _: data, not figures

    def add_figures(self, job_id: str, figures: Figures) -> None:
        """Add (or replace) figures of an ended job, e.g. those drawn after a cancellation."""
        with self._lock, self._db:
            if self._db.execute("SELECT 1 FROM jobs WHERE id = ?", (job_id,)).fetchone():
                insert_figures(self._db, job_id, figures)
