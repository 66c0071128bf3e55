"""The orchestrator: runs accepted jobs on Dask (an embedded LocalCluster, or an existing scheduler
given by its address or its scheduler file).

One Dask task per simulation; a sweep is one task per case, fitted here when the last one is back.
The task itself (:func:`.tasks.run_case_task`, or whatever settings.task names) runs in the workers;
it reports progress through worker events (topic ``flexswim-progress``) and polls a
``distributed.Event`` for cancellation, so a running job stops within about one simulated period
(queued tasks are simply cancelled).
The store stays the source of truth, and several service processes may share it: each Runner is one
*server* (a uuid, :attr:`Runner.server_id`) and runs only the jobs whose lease it holds
(:meth:`.store.JobStore.claim`: one atomic UPDATE, so each job is claimed by one server and its
``attempts`` counted then). A job submitted through a server is claimed by that server. Every
``lease/3`` s a heartbeat thread renews this server's leases, stops the jobs it no longer holds
(cancelled through another server, or taken over after a stall longer than the lease) and claims the
jobs left without a live lease: queued ones nobody holds, and those of a server that has died (its
lease expired, or at once when it is known dead on this host). At start-up the same takeover resumes
what a previous process left unfinished; a job that was running when its server died is run again
from the start, up to ``max_attempts`` claims. A clean shutdown releases this server's leases, so
that another server (or the next start) takes its unfinished jobs at once.

A sweep that is cancelled, or fails as a whole, keeps the cases that had finished (fitted when the
fit has enough of them) in its result.

The Runner is the hub of the rooms that do this, sharing one :class:`.running.RunnerState`: the
leases and heartbeat (:mod:`.heartbeat`), handing cases to Dask (:mod:`.dispatch`), gathering their
results and writing finished jobs (:mod:`.collect`, on the writer thread of :mod:`.writer`), a job's
outcome and a sweep's partial result (:mod:`.outcome`, figures drawn by :mod:`.drawing`), ending
jobs early (:mod:`.stopping`) and the watchdog (:mod:`.watchdog`).
"""

from __future__ import annotations

import importlib
import logging
import uuid
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from .collect import Collector
from .dispatch import Dispatcher
from .heartbeat import Heartbeat
from .rows import JobRow
from .running import FitFn, RunnerState, Running
from .settings import Settings
from .stopping import Stopper
from .store import JobStore
from .tasks import TOPIC
from .watchdog import Watchdog
from .writer import Writer

if TYPE_CHECKING:
    from distributed import Client

log = logging.getLogger("flexswim.service")

# The longest a health check waits for the Dask scheduler [s].
HEALTH_TIMEOUT = 2.0


def resolve(path: str) -> Callable[..., Any]:
    """The function named by "module:function"."""
    module, _, name = path.partition(":")
    try:
        fn: Callable[..., Any] = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ValueError(f"{path!r}: not an importable module:function ({exc})") from exc
    return fn


class Runner:
    """Submits jobs of a JobStore to Dask and writes their progress and results back."""

    def __init__(self, store: JobStore, settings: Settings):
        self.store, self.settings = store, settings
        # What runs a case and what fits a sweep (settings.task / settings.fit: faults are injected there).
        self.task = resolve(settings.task)
        fit: FitFn = resolve(settings.fit)
        self.state = RunnerState(server_id=uuid.uuid4().hex, fit=fit)
        self.cluster: Any = None
        self.writer = Writer(self.state.closing)
        self.collector = Collector(self.state, store, self.writer)
        self.dispatcher = Dispatcher(self.state, self.task, settings.case_time_limit, self.collector.watch)
        self.stopper = Stopper(self.state, store, self.writer)
        self.leases = Heartbeat(self.state, store, settings, self._run, self.stopper.let_go)
        self.watchdog = Watchdog(
            self.state,
            self.writer,
            self.collector,
            self.dispatcher,
            self.stopper,
            settings.max_attempts,
            self._subscribe,
        )
        # A job submitted through this server is created claimed by it (see JobStore.lease_new_jobs).
        store.lease_new_jobs(self.server_id, settings.lease)

    @property
    def server_id(self) -> str:
        """This server's name on leases (one per process and start)."""
        return self.state.server_id

    @property
    def client(self) -> Client | None:
        """The Dask client, once started."""
        return self.state.client

    @client.setter
    def client(self, client: Client | None) -> None:
        self.state.client = client

    @property
    def fit(self) -> FitFn:
        """What fits a sweep (settings.fit)."""
        return self.state.fit

    @fit.setter
    def fit(self, fit: FitFn) -> None:
        self.state.fit = fit

    # -- life cycle --------------------------------------------------------------------------------
    def start(self) -> None:
        """Connect (or start the embedded cluster), register this server on the store, take over the
        unfinished jobs nobody holds (:meth:`recover`) and start the heartbeat. Blocking: call it off
        the event loop."""
        from flexswim.fmu.studies.sweep import dask_client

        self.client, self.cluster = dask_client(
            self.settings.scheduler, self.settings.workers, scheduler_file=self.settings.scheduler_file
        )
        self._subscribe()
        self.watchdog.start()
        self.dispatcher.start()
        self.recover()
        self.leases.start()

    def _subscribe(self) -> None:
        """Ask the scheduler for the tasks' progress events (again, after it was lost)."""
        if self.client is not None:
            self.client.subscribe_topic(TOPIC, self.collector.on_event)

    def stop(self) -> None:
        """Stop the heartbeat, the client and the embedded cluster; then release this server's leases
        (its unfinished jobs are claimable at once, and are rerun by whichever server claims them)."""
        self.state.closing.set()  # results arriving from here on are not written: the jobs get rerun
        self.leases.stop()
        self.state.lost.set()
        self.dispatcher.wake()
        if self.client is not None:
            try:
                self.client.unsubscribe_topic(TOPIC)
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.writer.shutdown()
        self.leases.release()

    def heartbeat_once(self) -> None:
        """One beat of the heartbeat (:meth:`.heartbeat.Heartbeat.heartbeat_once`)."""
        self.leases.heartbeat_once()

    def recover(self) -> None:
        """Take over the unfinished jobs nobody holds a live lease of (:meth:`.heartbeat.Heartbeat.
        recover`): at start-up and on every heartbeat."""
        self.leases.recover()

    # -- jobs --------------------------------------------------------------------------------------
    def run_held(self, ids: list[str]) -> None:
        """Run those of the jobs ``ids`` that were created claimed by this server (through an API
        process that runs no jobs, see :mod:`.runner_process`) and are not running here yet."""
        if self.store.read_only or self.state.closing.is_set():
            return
        step = 500  # ids per SELECT: well within SQLite's limit on bound parameters
        for start in range(0, len(ids), step):
            for job in self.store.held(ids[start : start + step], self.server_id):
                self._run(job)

    def cancelled_elsewhere(self, job_id: str) -> None:
        """Job ``job_id`` was cancelled in the store by another process (an API process that runs no
        jobs): stop it now, as the next heartbeat would (its tasks told to stop, the finished cases of
        a sweep added to its result). Nothing if this server does not run it."""
        self.stopper.let_go(job_id)

    def cancel(self, job_id: str) -> bool:
        """queued/running -> cancelled (False if it had finished); see :meth:`.stopping.Stopper.cancel`."""
        return self.stopper.cancel(job_id)

    def workers(self) -> int:
        """Workers the scheduler knows of; 0 while it cannot be reached (answers within about 2 s)."""
        client = self.client
        if client is None or client.status != "running":
            return 0
        try:
            scheduler = client.scheduler
            if scheduler is None:  # not connected after all
                return 0
            info = client.sync(scheduler.identity, callback_timeout=HEALTH_TIMEOUT)
            return len(info["workers"])
        except Exception:  # noqa: BLE001 - a health check must answer
            return 0

    def dask_status(self) -> str:
        """The Dask client's connection: 'running' when connected, else e.g. 'connecting'."""
        return "none" if self.client is None else str(self.client.status)

    def submit(self, job: JobRow) -> None:
        """Submit a job just created: one task per case (a simulation is one case). A job created
        through this server's store is claimed by it already; one that is not is claimed now, and left
        to another server that has claimed it first."""
        self.leases.register()
        if job.get("lease_owner") == self.server_id:  # created claimed by this server
            self._run(job)
            return
        claimed = self.store.claim(job["id"], self.server_id, self.settings.lease)
        if claimed is None:
            log.info("job %s: already claimed (by another server, or by this one's heartbeat)", job["id"])
            return
        self._run(claimed)

    def submit_many(self, jobs: Sequence[JobRow]) -> None:
        """:meth:`submit` for each job, in order."""
        for job in jobs:
            self.submit(job)

    def _run(self, job: JobRow) -> None:
        """Submit the cases of a job this server has claimed: queued for the dispatcher thread (see
        :mod:`.dispatch`). If the scheduler cannot be reached, its cases are resubmitted when it is
        back (as cases lost with the scheduler are)."""
        body = job["body"]
        simulation = [{"spec": body.get("spec"), "animate": bool(body.get("animate"))}]
        cases = simulation if job["kind"] == "simulation" else body["cases"]
        state = Running(job["kind"], cases)
        with self.state.lock:
            if job["id"] in self.state.jobs:  # told twice (run_held read again after an error): runs once
                return
            self.state.jobs[job["id"]] = state
        self.dispatcher.run(job["id"], state)
