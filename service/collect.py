"""Gathering results: the progress events and the finished futures of this runner's cases, recorded
on the writer thread (never on the Dask client's event loop), and each job written once all its
cases are back (its outcome computed once: a sweep fitted and drawn).

The futures done while the writer thread was busy are fetched with one Client.gather (one round trip
to the scheduler for all of them). Only while this server holds a job's lease is it written; a job
the store refuses (a full or read-only disk) is kept and written again (:meth:`Collector.
retry_unwritten`, from the watchdog) until it can be.
"""

from __future__ import annotations

import logging
import sqlite3
from collections import deque
from typing import Any

from .outcome import as_result, finite, job_outcome, task_failure
from .running import Outcome, RunnerState, Running
from .store import JobStore
from .tasks import cancel_event_name
from .writer import Writer

log = logging.getLogger("flexswim.service")

ASK = object()  # a case's result not gathered yet: ask its future


class Collector:
    """Records what comes back of the cases in ``state.jobs`` and writes the jobs that are done."""

    def __init__(self, state: RunnerState, store: JobStore, writer: Writer):
        self.state, self.store, self.writer = state, store, writer
        # Finished futures wait here for the writer thread, which collects all that have gathered.
        self._done: deque[tuple[str, int, Any]] = deque()
        self._unwritten: dict[str, Running] = {}  # finished jobs the store could not take yet

    # -- on the Dask client's event loop -----------------------------------------------------------
    def watch(self, job_id: str, case: int, fut: Any) -> None:
        """Collect the result of case ``case`` of job ``job_id`` when its future is done."""
        fut.add_done_callback(lambda f: self.collect(job_id, case, f))

    def on_event(self, event: tuple[float, dict[str, Any]]) -> None:
        """A progress event of a task (topic ``flexswim-progress``): written on the writer thread."""
        _, msg = event
        self.writer.later(self.progress, msg["job"], msg["case"], msg["progress"])

    def collect(self, job_id: str, case: int, fut: Any) -> None:
        """A case's future is done: queue it for the writer thread. The first collection there takes
        every future queued by then; the later ones, queued with those futures, find none left."""
        self._done.append((job_id, case, fut))
        self.writer.later(self._collect_done)

    # -- on the writer thread ----------------------------------------------------------------------
    def progress(self, job_id: str, case: int, fraction: float) -> None:
        with self.state.lock:
            state = self.state.jobs.get(job_id)
            if state is None:
                return
            state.progress[case] = fraction
            total = (len(state.results) + sum(state.progress.values())) / len(state.cases)
        self.store.mark_progress(job_id, min(total, 0.99), self.state.server_id)

    def _collect_done(self) -> None:
        """The results of the futures done so far, fetched with one Client.gather, then written one
        job at a time (:meth:`on_done`; one that fails is logged, the others are still written)."""
        batch = []
        while self._done:  # the writer thread is the one consumer: what it saw queued is there
            batch.append(self._done.popleft())
        values = self._gather([fut for _, _, fut in batch if fut.status == "finished"])
        for job_id, case, fut in batch:
            try:
                self.on_done(job_id, case, fut, values.get(id(fut), ASK))
            except Exception:  # noqa: BLE001 - as the writer's guard, but for one job of the batch
                log.exception("writer: on_done('%s', %d)", job_id, case)

    def _gather(self, futures: list[Any]) -> dict[int, Any]:
        """{id(future): its result} of finished futures, in one Client.gather; {} for fewer than two,
        or if the gather fails (a worker lost meanwhile: each future is then asked on its own, and
        reports its own error)."""
        client = self.state.client
        if len(futures) < 2 or client is None:
            return {}
        try:
            results = client.gather(futures)
        except Exception:  # noqa: BLE001 - asked one by one instead
            return {}
        return {id(fut): res for fut, res in zip(futures, results, strict=True)}

    def on_done(self, job_id: str, case: int, fut: Any, value: Any = ASK) -> None:
        """Record the result of one case (``value``, or asked from ``fut`` if it is ASK), and write
        its job once all its cases are back."""
        if self.state.closing.is_set():
            return
        if fut.cancelled():  # by a cancellation (the job is gone from jobs), or lost with the scheduler
            with self.state.lock:
                state = self.state.jobs.get(job_id)
                if state is not None and state.futures.get(case) is fut:
                    state.lost.add(case)
                    self.state.lost.set()
            return
        try:
            res = as_result(fut.result() if value is ASK else value)
        except Exception as exc:  # the task raised, or KilledWorker after repeated worker deaths
            res = task_failure(exc)
        if res.get("cancelled"):
            return
        res = finite(res)
        with self.state.lock:
            state = self.state.jobs.get(job_id)
            if state is None:
                return
            state.results[case] = res
            state.progress.pop(case, None)
            done = len(state.results) == len(state.cases)
            if done:
                self.state.jobs.pop(job_id, None)
        if not done:
            try:
                self.progress(job_id, case, 0.0)
            except sqlite3.Error:  # progress is not worth keeping; the result is kept in memory
                pass
            return
        self.write_finished(job_id, state)

    def write_finished(self, job_id: str, state: Running) -> None:
        """Write a finished job, its outcome computed once (a sweep fitted and drawn). If the store
        cannot be written (a full or read-only disk), the job is kept in memory and written again every
        second until it can."""
        if state.outcome is None:
            try:
                state.outcome = job_outcome(job_id, state, self.state.fit)
            except Exception as exc:  # noqa: BLE001 - a bug in the fit must not leave the job running
                log.exception("job %s", job_id)
                state.outcome = Outcome("failed", None, f"{type(exc).__name__}: {exc}", {})
        status, result, error, figures = state.outcome
        try:
            # Only while this server holds the lease: a job cancelled or taken over meanwhile is left
            # as it is. (A job that finishes before its first progress event gets its started_at here.)
            written = self.store.finish(
                job_id, status, result=result, error=error, figures=figures, server=self.state.server_id
            )
        except sqlite3.Error as exc:
            log.error("job %s: the store cannot be written (%s); retrying", job_id, exc)
            with self.state.lock:
                self._unwritten[job_id] = state
            return
        if not written:
            # Cancelled while its last case was being fitted: a sweep keeps the cases it had finished.
            if state.kind == "sweep" and status == "succeeded" and result is not None:
                self.store.attach_partial(job_id, result, figures, server=self.state.server_id)
            log.info("job %s: not written (cancelled, or held by another server now)", job_id)
            return
        if not any(r.get("_cancel_event") for r in state.results.values()):
            return  # no task asked the scheduler about the cancel event: nothing to tidy (no round trip)
        try:
            from distributed import Event

            Event(cancel_event_name(job_id), client=self.state.client).clear()
        except Exception:  # noqa: BLE001 - only tidying the scheduler
            pass

    @property
    def unwritten(self) -> bool:
        """Whether finished jobs wait for the store to take them."""
        return bool(self._unwritten)

    def retry_unwritten(self) -> None:
        with self.state.lock:
            todo = list(self._unwritten.items())
            self._unwritten.clear()
        for job_id, state in todo:
            self.write_finished(job_id, state)
