"""This server's leases: its registration on the store, the heartbeat thread that renews its leases
every ``lease/3`` s, lets go of the jobs it no longer holds and takes over the jobs left without a
live lease (:meth:`Heartbeat.recover`, at start-up too), and the release of its leases at a clean
shutdown (so that another server, or the next start, takes its unfinished jobs at once)."""

from __future__ import annotations

import logging
import sqlite3
import threading
from collections.abc import Callable

from .rows import JobRow
from .running import RunnerState
from .settings import Settings
from .store import JobStore

log = logging.getLogger("flexswim.service")


class Heartbeat:
    """Holds this server's leases on ``store``: claimed jobs are handed to ``run``; a job no longer
    held is handed to ``let_go``."""

    def __init__(
        self,
        state: RunnerState,
        store: JobStore,
        settings: Settings,
        run: Callable[[JobRow], None],
        let_go: Callable[[str], None],
    ):
        self.state, self.store, self.settings, self.run, self.let_go = state, store, settings, run, let_go
        self.registered = False
        self._stopped = threading.Event()  # ends the heartbeat
        self._beat: threading.Thread | None = None

    @property
    def interval(self) -> float:
        """Seconds between two renewals of this server's leases: a third of the lease, so that two
        missed heartbeats still leave the lease valid."""
        return self.settings.lease / 3

    def start(self) -> None:
        """Start the heartbeat thread (not on a read-only store: it holds no leases)."""
        if not self.store.read_only:
            self._beat = threading.Thread(target=self._heartbeat, name="flexswim-heartbeat", daemon=True)
            self._beat.start()

    def register(self) -> None:
        """Register this server on the store, once."""
        if not self.registered and not self.store.read_only:
            self.store.register_server(self.state.server_id)
            self.registered = True

    def stop(self) -> None:
        """End the heartbeat: no beat starts from here on."""
        self._stopped.set()

    def release(self) -> None:
        """After :meth:`stop`: release this server's leases (its unfinished jobs are claimable at
        once, and are rerun by whichever server claims them) and forget it on the store."""
        if self._beat is not None:  # a beat under way ends before the leases are released
            self._beat.join(timeout=self.settings.lease)
        if self.registered:
            try:
                self.store.unregister_server(self.state.server_id)
            except sqlite3.Error as exc:  # the leases then expire on their own
                log.warning("could not release this server's leases (%s)", exc)

    def _heartbeat(self) -> None:
        """Every :attr:`interval` s until stopped: :meth:`heartbeat_once`. A store error is logged and
        the beat tried again (if it lasts a lease, another server takes the jobs over)."""
        while not self._stopped.wait(self.interval):
            try:
                self.heartbeat_once()
            except sqlite3.Error as exc:  # a full or read-only disk: the next beat tries again
                log.warning("heartbeat: the job store cannot be written (%s)", exc)
            except Exception:  # noqa: BLE001 - the next beat tries again
                log.exception("heartbeat")

    def heartbeat_once(self) -> None:
        """Renew this server's leases, stop the jobs it no longer holds, and take over the jobs left
        without a live lease (:meth:`recover`)."""
        with self.state.lock:
            known = list(self.state.jobs)  # before renewing: a job claimed from here on is not judged now
        held = self.store.renew(self.state.server_id, self.settings.lease)
        for job_id in known:
            if job_id not in held:
                self.let_go(job_id)
        self.recover()

    def recover(self) -> None:
        """Claim and run the unfinished jobs nobody holds a live lease of: queued ones not yet
        claimed, those whose lease has expired, and those of servers known dead (on this host, their
        process gone). Each is claimed atomically (a job another server claims first is left to it);
        one that was running starts again from scratch, and one that was running through
        ``max_attempts`` claims is failed with the reason. Called at start-up and on every heartbeat.
        Not on a read-only store: results could not be written; a start on a writable one runs them."""
        if self.store.read_only:
            if not self.registered:
                log.warning("the job store %s is read-only: serving reads, refusing writes", self.store.path)
            return
        self.register()
        client, closing = self.state.client, self.state.closing
        if closing.is_set() or (client is not None and client.status != "running"):
            return  # claim nothing while stopping, or while the scheduler is away
        server = self.state.server_id
        dead = self.store.dead_servers()
        for job in self.store.claimable(server, dead):
            if closing.is_set():
                return
            claimed = self.store.claim(
                job["id"], server, self.settings.lease, self.settings.max_attempts, dead
            )
            if claimed is None:  # another server was quicker
                continue
            if claimed["status"] == "failed":
                log.warning("job %s: %s", job["id"], claimed["error"])
                continue
            log.info("job %s: taken over (attempt %d)", job["id"], claimed["attempts"])
            self.run(claimed)
