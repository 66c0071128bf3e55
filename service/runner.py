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
"""

from __future__ import annotations

import importlib
import json
import logging
import math
import sqlite3
import tempfile
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from flexswim.fmu.model.schema import Spec

from .settings import Settings
from .store import JobStore
from .tasks import TOPIC, cancel_event_name, jsonable

log = logging.getLogger("flexswim.service")

# The longest a health check waits for the Dask scheduler [s].
HEALTH_TIMEOUT = 2.0
DISPATCH_BATCH = 256  # jobs handed to Dask in one Client.map at most
_ASK = object()  # a case's result not gathered yet: ask its future


def resolve(path: str) -> Callable[..., Any]:
    """The function named by "module:function"."""
    module, _, name = path.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ValueError(f"{path!r}: not an importable module:function ({exc})") from exc


def nonfinite_fields(result: dict) -> list[str]:
    """Top-level numbers of a result that are NaN or infinite."""
    return [k for k, v in result.items() if isinstance(v, float) and not math.isfinite(v)]


def sweep_figure_bytes(cases: list[dict], fit: dict) -> dict[str, bytes]:
    """The sweep figures of flexswim.fmu.studies.figures as {name: PNG bytes}."""
    from flexswim.fmu.studies.figures import sweep_figures

    with tempfile.TemporaryDirectory(prefix="flexswim-figures-") as tmp:
        return {p.stem: p.read_bytes() for p in sweep_figures(cases, fit, tmp)}


@dataclass
class _Running:
    """The futures of one job and what has come back."""

    kind: str
    cases: list[dict]
    futures: dict = field(default_factory=dict)  # case -> its current Dask future
    results: dict[int, dict] = field(default_factory=dict)
    progress: dict[int, float] = field(default_factory=dict)
    lost: set[int] = field(default_factory=set)  # cases whose tasks the scheduler lost
    resubmits: int = 0
    outcome: tuple | None = None  # (status, result, error, figures) once computed


def _stripped(result: dict) -> dict:
    """A case's result without what the task passes to the runner only (keys starting with _)."""
    return {k: v for k, v in result.items() if not k.startswith("_")}


class Runner:
    """Submits jobs of a JobStore to Dask and writes their progress and results back."""

    def __init__(self, store: JobStore, settings: Settings):
        self.store, self.settings = store, settings
        self.server_id = uuid.uuid4().hex  # this server's name on leases (one per process and start)
        self.client = self.cluster = None
        self._jobs: dict[str, _Running] = {}
        self._lock = threading.Lock()
        self._closing = False
        # Progress writes leave the Dask client's event loop through this thread.
        self._writer = ThreadPoolExecutor(1, thread_name_prefix="flexswim-store")
        self._lost = threading.Event()  # set when a case's task was lost with the scheduler
        self._unwritten: dict[str, _Running] = {}  # finished jobs the store could not take yet
        self._stopped = threading.Event()  # ends the heartbeat
        self._beat: threading.Thread | None = None
        self._registered = False
        # Jobs claimed here wait in _pending for the dispatcher thread, which hands all that have
        # gathered to Dask in one Client.map (one scheduler update for many tasks) off the request
        # path. None (not started, as in the runner tests): a job is handed over at once.
        self._pending: deque[tuple[str, _Running]] = deque()
        self._dispatch_wake = threading.Event()
        self._dispatcher: threading.Thread | None = None
        # Finished futures wait in _done for the writer thread, which collects the results of all
        # that have gathered with one Client.gather (see _collect).
        self._done: deque[tuple[str, int, Any]] = deque()
        # What runs a case and what fits a sweep (settings.task / settings.fit: faults are injected there).
        self.task = resolve(settings.task)
        self.fit = resolve(settings.fit)
        # A job submitted through this server is created claimed by it (see JobStore.lease_new_jobs).
        store.lease_new_jobs(self.server_id, settings.lease)

    # -- life cycle --------------------------------------------------------------------------------
    def start(self) -> None:
        """Connect (or start the embedded cluster), register this server on the store, take over the
        unfinished jobs nobody holds (:meth:`recover`) and start the heartbeat. Blocking: call it off
        the event loop."""
        from flexswim.fmu.studies.sweep import dask_client

        self.client, self.cluster = dask_client(
            self.settings.scheduler, self.settings.workers, scheduler_file=self.settings.scheduler_file
        )
        self.client.subscribe_topic(TOPIC, self._on_event)
        threading.Thread(target=self._watchdog, name="flexswim-watchdog", daemon=True).start()
        self._dispatcher = threading.Thread(target=self._dispatch_loop, name="flexswim-dispatch", daemon=True)
        self._dispatcher.start()
        self.recover()
        if not self.store.read_only:
            self._beat = threading.Thread(target=self._heartbeat, name="flexswim-heartbeat", daemon=True)
            self._beat.start()

    @property
    def heartbeat_interval(self) -> float:
        """Seconds between two renewals of this server's leases: a third of the lease, so that two
        missed heartbeats still leave the lease valid."""
        return self.settings.lease / 3

    def _heartbeat(self) -> None:
        """Every :attr:`heartbeat_interval` s until stopped: :meth:`heartbeat_once`. A store error is
        logged and the beat tried again (if it lasts a lease, another server takes the jobs over)."""
        while not self._stopped.wait(self.heartbeat_interval):
            try:
                self.heartbeat_once()
            except sqlite3.Error as exc:  # a full or read-only disk: the next beat tries again
                log.warning("heartbeat: the job store cannot be written (%s)", exc)
            except Exception:  # noqa: BLE001 - the next beat tries again
                log.exception("heartbeat")

    def heartbeat_once(self) -> None:
        """Renew this server's leases, stop the jobs it no longer holds, and take over the jobs left
        without a live lease (:meth:`recover`)."""
        with self._lock:
            known = list(self._jobs)  # before renewing: a job claimed from here on is not judged now
        held = self.store.renew(self.server_id, self.settings.lease)
        for job_id in known:
            if job_id not in held:
                self._let_go(job_id)
        self.recover()

    def _let_go(self, job_id: str) -> None:
        """Stop running a job this server no longer holds. Cancelled (through another server): its
        tasks are told to stop and the finished cases of a sweep are added to its result if it has none.
        Taken over by another server (this one stalled past its lease): its futures are released but
        the shared cancel event is left alone, as the new holder's tasks read it too; what this server
        computes from here on is not written (only the lease holder writes)."""
        with self._lock:
            state = self._jobs.pop(job_id, None)
        if state is None:
            return
        status = self.store.status_of(job_id)
        log.warning("job %s: no longer held by this server (%s); stopping it here", job_id, status)
        if status == "cancelled":
            self._set_cancel_event(job_id)
            partial = self._partial_result(job_id, state)
            if partial is not None and self.store.attach_partial(job_id, partial, server=self.server_id):
                self._later(self._draw_partial_figures, job_id, partial)
        for fut in list(state.futures.values()):
            fut.cancel()

    def _watchdog(self) -> None:
        """Once a second: write the finished jobs the store refused (full or read-only disk), and
        resubmit the cases whose tasks a lost scheduler took with it once the client is connected
        again (Dask cancels every pending future when its scheduler goes away). A job that loses its
        tasks more than max_attempts times fails with the reason."""
        while not self._closing:
            if self._unwritten:
                self._later(self._retry_unwritten)
            if not self._lost.wait(1.0) or self._closing:
                continue
            if self.client.status != "running":  # reconnecting: the scheduler is still away
                time.sleep(0.5)
                continue
            self._lost.clear()
            try:
                self.client.subscribe_topic(TOPIC, self._on_event)  # the new scheduler knows nothing
            except Exception:  # noqa: BLE001 - progress is cosmetic; results are not
                log.warning("could not subscribe to progress events again")
            with self._lock:
                todo = [(j, st, sorted(st.lost)) for j, st in self._jobs.items() if st.lost]
                for _, st, _ in todo:
                    st.lost.clear()
                    st.resubmits += 1
            for job_id, st, cases in todo:
                if st.resubmits > self.settings.max_attempts:
                    with self._lock:
                        self._jobs.pop(job_id, None)
                    partial = self._partial_result(job_id, st)
                    if (
                        self.store.finish(
                            job_id,
                            "failed",
                            result=partial,
                            error=f"its Dask tasks were lost {st.resubmits} times (scheduler restarts)",
                            server=self.server_id,
                        )
                        and partial is not None
                    ):
                        self._later(self._draw_partial_figures, job_id, partial)
                    continue
                log.warning("job %s: resubmitting %d case(s) lost with the scheduler", job_id, len(cases))
                with self._lock:
                    for i in cases:  # a late callback of the lost future is ignored from here on
                        st.futures.pop(i, None)
                self._dispatch([(job_id, st)])  # disconnected again: marked lost, tried once more later

    def stop(self) -> None:
        """Stop the heartbeat, the client and the embedded cluster; then release this server's leases
        (its unfinished jobs are claimable at once, and are rerun by whichever server claims them)."""
        self._closing = True  # results arriving from here on are not written: the jobs get rerun
        self._stopped.set()
        self._lost.set()
        self._dispatch_wake.set()
        if self.client is not None:
            try:
                self.client.unsubscribe_topic(TOPIC)
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self._writer.shutdown(wait=True)
        if self._beat is not None:  # a beat under way ends before the leases are released
            self._beat.join(timeout=self.settings.lease)
        if self._registered:
            try:
                self.store.unregister_server(self.server_id)
            except sqlite3.Error as exc:  # the leases then expire on their own
                log.warning("could not release this server's leases (%s)", exc)

    def recover(self) -> None:
        """Claim and submit the unfinished jobs nobody holds a live lease of: queued ones not yet
        claimed, those whose lease has expired, and those of servers known dead (on this host, their
        process gone). Each is claimed atomically (a job another server claims first is left to it);
        one that was running starts again from scratch, and one that was running through
        ``max_attempts`` claims is failed with the reason. Called at start-up and on every heartbeat.
        Not on a read-only store: results could not be written; a start on a writable one runs them."""
        if self.store.read_only:
            if not self._registered:
                log.warning("the job store %s is read-only: serving reads, refusing writes", self.store.path)
            return
        if not self._registered:
            self.store.register_server(self.server_id)
            self._registered = True
        if self._closing or (self.client is not None and self.client.status != "running"):
            return  # claim nothing while stopping, or while the scheduler is away
        dead = self.store.dead_servers()
        for job in self.store.claimable(self.server_id, dead):
            if self._closing:
                return
            claimed = self.store.claim(
                job["id"], self.server_id, self.settings.lease, self.settings.max_attempts, dead
            )
            if claimed is None:  # another server was quicker
                continue
            if claimed["status"] == "failed":
                log.warning("job %s: %s", job["id"], claimed["error"])
                continue
            log.info("job %s: taken over (attempt %d)", job["id"], claimed["attempts"])
            self._run(claimed)

    def run_held(self, ids: list[str]) -> None:
        """Run those of the jobs ``ids`` that were created claimed by this server (through an API
        process that runs no jobs, see :mod:`.runner_process`) and are not running here yet."""
        if self.store.read_only or self._closing:
            return
        step = 500  # ids per SELECT: well within SQLite's limit on bound parameters
        for start in range(0, len(ids), step):
            for job in self.store.held(ids[start : start + step], self.server_id):
                self._run(job)

    def cancelled_elsewhere(self, job_id: str) -> None:
        """Job ``job_id`` was cancelled in the store by another process (an API process that runs no
        jobs): stop it now, as the next heartbeat would (its tasks told to stop, the finished cases of
        a sweep added to its result). Nothing if this server does not run it."""
        self._let_go(job_id)

    def workers(self) -> int:
        """Workers the scheduler knows of; 0 while it cannot be reached (answers within about 2 s)."""
        if self.client is None or self.client.status != "running":
            return 0
        try:
            info = self.client.sync(self.client.scheduler.identity, callback_timeout=HEALTH_TIMEOUT)
            return len(info["workers"])
        except Exception:  # noqa: BLE001 - a health check must answer
            return 0

    def dask_status(self) -> str:
        """The Dask client's connection: 'running' when connected, else e.g. 'connecting'."""
        return "none" if self.client is None else str(self.client.status)

    # -- jobs --------------------------------------------------------------------------------------
    def submit(self, job: dict) -> None:
        """Submit a job just created: one task per case (a simulation is one case). A job created
        through this server's store is claimed by it already; one that is not is claimed now, and left
        to another server that has claimed it first."""
        if not self._registered and not self.store.read_only:
            self.store.register_server(self.server_id)
            self._registered = True
        if job.get("lease_owner") == self.server_id:  # created claimed by this server
            self._run(job)
            return
        claimed = self.store.claim(job["id"], self.server_id, self.settings.lease)
        if claimed is None:
            log.info("job %s: already claimed (by another server, or by this one's heartbeat)", job["id"])
            return
        self._run(claimed)

    def submit_many(self, jobs: list[dict]) -> None:
        """:meth:`submit` for each job, in order."""
        for job in jobs:
            self.submit(job)

    def _run(self, job: dict) -> None:
        """Submit the cases of a job this server has claimed: queued for the dispatcher thread (see
        :meth:`_dispatch`). If the scheduler cannot be reached, its cases are resubmitted when it is
        back (as cases lost with the scheduler are)."""
        body = job["body"]
        cases = [{"spec": body["spec"]}] if job["kind"] == "simulation" else body["cases"]
        state = _Running(job["kind"], cases)
        with self._lock:
            if job["id"] in self._jobs:  # told twice (run_held read again after an error): runs once
                return
            self._jobs[job["id"]] = state
        if self._dispatcher is None:
            self._dispatch([(job["id"], state)])
            return
        self._pending.append((job["id"], state))
        self._dispatch_wake.set()

    def _dispatch_loop(self) -> None:
        """The dispatcher thread: hand the jobs queued by :meth:`_run` to Dask, as many as have
        gathered (up to DISPATCH_BATCH) at a time, until the runner stops."""
        while not self._closing:
            self._dispatch_wake.wait(1.0)
            self._dispatch_wake.clear()
            while self._pending and not self._closing:
                batch = []
                while self._pending and len(batch) < DISPATCH_BATCH:
                    batch.append(self._pending.popleft())
                try:
                    self._dispatch(batch)
                except Exception:  # noqa: BLE001 - the thread must live; the jobs are retried as lost
                    log.exception("dispatching %d job(s)", len(batch))
                    self._mark_lost(batch)

    def _mark_lost(self, batch: list[tuple[str, _Running]]) -> None:
        """The cases of these jobs that have no future are lost: the watchdog submits them again."""
        with self._lock:
            for _, state in batch:
                state.lost.update(i for i in range(len(state.cases)) if i not in state.futures)
        self._lost.set()

    def _dispatch(self, batch: list[tuple[str, _Running]]) -> None:
        """Submit every case of the jobs in ``batch`` that are still this runner's (a job cancelled
        or let go while it waited is skipped) with one Client.map. If the scheduler cannot be
        reached, the cases are marked lost: the watchdog submits them once it is back."""
        with self._lock:
            calls = [
                (job_id, state, i)
                for job_id, state in batch
                if self._jobs.get(job_id) is state
                for i in range(len(state.cases))
                if i not in state.futures
            ]
        if not calls:
            return
        stamp = time.time_ns()
        try:
            futures = self.client.map(
                self.task,
                [job_id for job_id, _, _ in calls],
                [i for _, _, i in calls],
                [json.dumps(state.cases[i]["spec"]) for _, state, i in calls],
                [state.kind == "simulation" for _, state, _ in calls],
                [self.settings.case_time_limit] * len(calls),
                key=[f"flexswim-{job_id}-{i}-{stamp}" for job_id, _, i in calls],
                pure=False,
            )
        except Exception:  # noqa: BLE001 - disconnected: the watchdog submits them once connected
            log.warning("%d job(s): the scheduler cannot be reached; submitting once it is back", len(batch))
            self._mark_lost(batch)
            return
        with self._lock:
            for (_, state, i), fut in zip(calls, futures, strict=True):
                state.futures[i] = fut
        for (job_id, _, i), fut in zip(calls, futures, strict=True):
            # Results are written (and sweeps fitted and drawn) on the writer thread, never on the
            # Dask client's event loop.
            fut.add_done_callback(lambda f, job_id=job_id, i=i: self._collect(job_id, i, f))

    def cancel(self, job_id: str) -> bool:
        """queued/running -> cancelled; stops its tasks (False if it had finished). The cases of a
        sweep that had finished here are kept in its result (fitted, their figures drawn afterwards);
        a job run by another server is stopped by that server at its next heartbeat (at once, through
        the cancel event, when both use one Dask scheduler), which then adds its finished cases."""
        with self._lock:
            state = self._jobs.pop(job_id, None)  # late results of its cases are ignored from here on
        partial = self._partial_result(job_id, state) if state is not None else None
        if not self.store.finish(job_id, "cancelled", result=partial, error="cancelled by request"):
            if state is not None:  # it had finished (or is being written): leave it as it was
                with self._lock:
                    self._jobs.setdefault(job_id, state)
            return False
        if partial is not None:
            self._later(self._draw_partial_figures, job_id, partial)
        self._set_cancel_event(job_id)
        if state is not None:
            for fut in list(state.futures.values()):
                fut.cancel()
        return True

    def _set_cancel_event(self, job_id: str) -> None:
        if self.client is None:
            return
        try:
            from distributed import Event

            Event(cancel_event_name(job_id), client=self.client).set()
        except Exception:  # noqa: BLE001 - scheduler away: its tasks are cancelled with it
            log.warning("job %s: could not set its cancel event", job_id)

    def _partial_result(self, job_id: str, state: _Running) -> dict | None:
        """The result of a sweep ended before all its cases were back: the finished cases (each with
        ``case``, its index in the sweep), their fit (which fits only what has enough points, as for a
        whole sweep) and ``partial`` (cases done and in all). None for a simulation, or if no case
        had finished."""
        with self._lock:
            done = dict(state.results)
        if state.kind != "sweep" or not done:
            return None
        from flexswim.fmu.studies.sweep import assemble_cases

        order = sorted(done)
        specs = [(state.cases[i].get("study"), Spec.model_validate(state.cases[i]["spec"])) for i in order]
        cases = assemble_cases(specs, [_stripped(done[i]) for i in order])
        for i, case in zip(order, cases, strict=True):
            case["case"] = i
        try:
            fit = self.fit(cases)
        except Exception as exc:  # noqa: BLE001 - the cases matter more than their fit
            log.exception("job %s: fit of the finished cases", job_id)
            fit = {"n_cases": len(cases), "n_used": 0, "notes": [f"not fitted ({type(exc).__name__}: {exc})"]}
        partial = {"cases_done": len(cases), "cases_total": len(state.cases)}
        return jsonable({"cases": cases, "fit": fit, "partial": partial})

    def _draw_partial_figures(self, job_id: str, result: dict) -> None:
        """Draw the sweep figures of a partial result and add them to its (ended) job."""
        try:
            figures = sweep_figure_bytes(result["cases"], result["fit"])
        except Exception:  # noqa: BLE001 - the numbers matter more than the pictures
            log.exception("job %s: sweep figures of the finished cases", job_id)
            return
        if figures:
            self.store.add_figures(job_id, figures)

    # -- callbacks ---------------------------------------------------------------------------------
    def _later(self, fn, *args) -> None:
        """Run fn(*args) on the writer thread (the one thread that writes results), logging failures."""

        def guarded() -> None:
            try:
                fn(*args)
            except Exception:  # noqa: BLE001 - a store error must be seen, and must not stop the thread
                log.exception("writer: %s%s", fn.__name__, args[:2])

        if not self._closing:
            try:
                self._writer.submit(guarded)
            except RuntimeError:  # shut down meanwhile: the job is rerun at the next start
                pass

    def _on_event(self, event: tuple) -> None:
        _, msg = event
        self._later(self._progress, msg["job"], msg["case"], msg["progress"])

    def _progress(self, job_id: str, case: int, fraction: float) -> None:
        with self._lock:
            state = self._jobs.get(job_id)
            if state is None:
                return
            state.progress[case] = fraction
            total = (len(state.results) + sum(state.progress.values())) / len(state.cases)
        self.store.mark_progress(job_id, min(total, 0.99), self.server_id)

    def _collect(self, job_id: str, case: int, fut) -> None:
        """A case's future is done (called on the Dask client's event loop): queue it for the writer
        thread. The first collection there takes every future queued by then; the later ones, queued
        with those futures, find none left."""
        self._done.append((job_id, case, fut))
        self._later(self._collect_done)

    def _collect_done(self) -> None:
        """(writer thread) The results of the futures done so far, fetched with one Client.gather
        (one round trip to the scheduler for all of them, where each fut.result() is one of its own),
        then written one job at a time (:meth:`_on_done`; one that fails is logged, the others are
        still written)."""
        batch = []
        while self._done:  # the writer thread is the one consumer: what it saw queued is there
            batch.append(self._done.popleft())
        values = self._gather([fut for _, _, fut in batch if fut.status == "finished"])
        for job_id, case, fut in batch:
            try:
                self._on_done(job_id, case, fut, values.get(id(fut), _ASK))
            except Exception:  # noqa: BLE001 - as _later's guard, but for one job of the batch
                log.exception("writer: _on_done('%s', %d)", job_id, case)

    def _gather(self, futures: list) -> dict[int, Any]:
        """{id(future): its result} of finished futures, in one Client.gather; {} for fewer than two,
        or if the gather fails (a worker lost meanwhile: each future is then asked on its own, and
        reports its own error)."""
        if len(futures) < 2:
            return {}
        try:
            results = self.client.gather(futures)
        except Exception:  # noqa: BLE001 - asked one by one instead
            return {}
        return {id(fut): res for fut, res in zip(futures, results, strict=True)}

    def _on_done(self, job_id: str, case: int, fut, value: Any = _ASK) -> None:
        """Record the result of one case (``value``, or asked from ``fut`` if it is _ASK), and write
        its job once all its cases are back."""
        if self._closing:
            return
        if fut.cancelled():  # by cancel() (the job is gone from _jobs), or lost with the scheduler
            with self._lock:
                state = self._jobs.get(job_id)
                if state is not None and state.futures.get(case) is fut:
                    state.lost.add(case)
                    self._lost.set()
            return
        try:
            res = fut.result() if value is _ASK else value
        except Exception as exc:  # the task raised, or KilledWorker after repeated worker deaths
            res = {"converged": False, "failure": f"the task failed: {type(exc).__name__}: {exc}"}
        if not isinstance(res, dict):
            res = {"converged": False, "failure": f"the case returned {type(res).__name__}, not a result"}
        if res.get("cancelled"):
            return
        bad = nonfinite_fields(res)
        if bad:  # a result is finite or it is a failure: NaN never reaches a client as a number
            res = dict(res, converged=False, St=None)
            res["failure"] = f"non-finite numbers in the result ({', '.join(bad)})" + (
                f"; {res['failure']}" if res.get("failure") else ""
            )
        with self._lock:
            state = self._jobs.get(job_id)
            if state is None:
                return
            state.results[case] = res
            state.progress.pop(case, None)
            done = len(state.results) == len(state.cases)
            if done:
                self._jobs.pop(job_id, None)
        if not done:
            try:
                self._progress(job_id, case, 0.0)
            except sqlite3.Error:  # progress is not worth keeping; the result is kept in memory
                pass
            return
        self._write_finished(job_id, state)

    def _write_finished(self, job_id: str, state: _Running) -> None:
        """Write a finished job, its outcome computed once (a sweep fitted and drawn). If the store
        cannot be written (a full or read-only disk), the job is kept in memory and written again every
        second until it can."""
        if state.outcome is None:
            try:
                state.outcome = self._outcome(job_id, state)
            except Exception as exc:  # noqa: BLE001 - a bug in the fit must not leave the job running
                log.exception("job %s", job_id)
                state.outcome = ("failed", None, f"{type(exc).__name__}: {exc}", {})
        status, result, error, figures = state.outcome
        try:
            # Only while this server holds the lease: a job cancelled or taken over meanwhile is left
            # as it is. (A job that finishes before its first progress event gets its started_at here.)
            written = self.store.finish(
                job_id, status, result=result, error=error, figures=figures, server=self.server_id
            )
        except sqlite3.Error as exc:
            log.error("job %s: the store cannot be written (%s); retrying", job_id, exc)
            with self._lock:
                self._unwritten[job_id] = state
            return
        if not written:
            # Cancelled while its last case was being fitted: a sweep keeps the cases it had finished.
            if state.kind == "sweep" and status == "succeeded" and result is not None:
                self.store.attach_partial(job_id, result, figures, server=self.server_id)
            log.info("job %s: not written (cancelled, or held by another server now)", job_id)
            return
        if not any(r.get("_cancel_event") for r in state.results.values()):
            return  # no task asked the scheduler about the cancel event: nothing to tidy (no round trip)
        try:
            from distributed import Event

            Event(cancel_event_name(job_id), client=self.client).clear()
        except Exception:  # noqa: BLE001 - only tidying the scheduler
            pass

    def _retry_unwritten(self) -> None:
        with self._lock:
            todo = list(self._unwritten.items())
            self._unwritten.clear()
        for job_id, state in todo:
            self._write_finished(job_id, state)

    def _outcome(self, job_id: str, state: _Running) -> tuple[str, dict | None, str | None, dict]:
        """(status, result, error, figures) of a job whose cases are all back."""
        if state.kind == "simulation":
            figures = state.results[0].get("_figures") or {}
            res = _stripped(state.results[0])
            if res.get("St") is None and res.get("failure"):
                return "failed", jsonable(res), res["failure"], {}
            return "succeeded", jsonable(res), None, figures
        from flexswim.fmu.studies.sweep import assemble_cases

        specs = [(case.get("study"), Spec.model_validate(case["spec"])) for case in state.cases]
        # assemble_cases adds each case's validated spec, study and hash (as the CLI's sweeps do).
        cases = assemble_cases(specs, [_stripped(state.results[i]) for i in range(len(state.cases))])
        try:
            fit = self.fit(cases)
        except Exception as exc:  # noqa: BLE001 - a bug in the fit fails the job, but keeps its cases
            log.exception("job %s: fit", job_id)
            error = f"the fit failed: {type(exc).__name__}: {exc}"
            fit = {"n_cases": len(cases), "n_used": 0, "notes": [error]}
            return "failed", jsonable({"cases": cases, "fit": fit}), error, {}
        try:
            figures = sweep_figure_bytes(cases, fit)
        except Exception:  # noqa: BLE001 - the numbers matter more than the pictures
            log.exception("job %s: sweep figures", job_id)
            figures = {}
        return "succeeded", jsonable({"cases": cases, "fit": fit}), None, figures
