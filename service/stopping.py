"""Ending a job before all its cases are back: a cancellation by request, letting go of a job this
server holds no more (cancelled through another server, or taken over after a stall), and failing a
job whose tasks the scheduler lost too often. A sweep keeps the cases that had finished (its partial
result, :func:`.outcome.partial_result`), their figures drawn afterwards on the writer thread.

A cancelled job's running tasks are told to stop through its ``distributed.Event`` (which they poll:
they stop within about one simulated period); its queued tasks are cancelled.
"""

from __future__ import annotations

import logging
from typing import Any

from .drawing import sweep_figure_bytes
from .outcome import partial_result
from .running import RunnerState, Running
from .store import JobStore
from .tasks import cancel_event_name
from .writer import Writer

log = logging.getLogger("flexswim.service")


class Stopper:
    """Stops the jobs of ``state.jobs`` early and writes what they had finished."""

    def __init__(self, state: RunnerState, store: JobStore, writer: Writer):
        self.state, self.store, self.writer = state, store, writer

    def cancel(self, job_id: str) -> bool:
        """queued/running -> cancelled; stops its tasks (False if it had finished). The cases of a
        sweep that had finished here are kept in its result (fitted, their figures drawn afterwards);
        a job run by another server is stopped by that server at its next heartbeat (at once, through
        the cancel event, when both use one Dask scheduler), which then adds its finished cases."""
        with self.state.lock:
            state = self.state.jobs.pop(job_id, None)  # late results of its cases are ignored from here on
        partial = self.partial(job_id, state) if state is not None else None
        if not self.store.finish(job_id, "cancelled", result=partial, error="cancelled by request"):
            if state is not None:  # it had finished (or is being written): leave it as it was
                with self.state.lock:
                    self.state.jobs.setdefault(job_id, state)
            return False
        if partial is not None:
            self.writer.later(self.draw_partial_figures, job_id, partial)
        self.set_cancel_event(job_id)
        if state is not None:
            for fut in list(state.futures.values()):
                fut.cancel()
        return True

    def let_go(self, job_id: str) -> None:
        """Stop running a job this server no longer holds. Cancelled (through another server): its
        tasks are told to stop and the finished cases of a sweep are added to its result if it has none.
        Taken over by another server (this one stalled past its lease): its futures are released but
        the shared cancel event is left alone, as the new holder's tasks read it too; what this server
        computes from here on is not written (only the lease holder writes)."""
        with self.state.lock:
            state = self.state.jobs.pop(job_id, None)
        if state is None:
            return
        status = self.store.status_of(job_id)
        log.warning("job %s: no longer held by this server (%s); stopping it here", job_id, status)
        if status == "cancelled":
            self.set_cancel_event(job_id)
            partial = self.partial(job_id, state)
            server = self.state.server_id
            if partial is not None and self.store.attach_partial(job_id, partial, server=server):
                self.writer.later(self.draw_partial_figures, job_id, partial)
        for fut in list(state.futures.values()):
            fut.cancel()

    def fail_lost(self, job_id: str, state: Running) -> None:
        """Fail a job whose tasks the scheduler lost more than max_attempts times (it is out of the
        runner's table already), keeping a sweep's finished cases."""
        partial = self.partial(job_id, state)
        if (
            self.store.finish(
                job_id,
                "failed",
                result=partial,
                error=f"its Dask tasks were lost {state.resubmits} times (scheduler restarts)",
                server=self.state.server_id,
            )
            and partial is not None
        ):
            self.writer.later(self.draw_partial_figures, job_id, partial)

    def set_cancel_event(self, job_id: str) -> None:
        """Tell the tasks of job ``job_id`` to stop (they poll its cancel event)."""
        if self.state.client is None:
            return
        try:
            from distributed import Event

            Event(cancel_event_name(job_id), client=self.state.client).set()
        except Exception:  # noqa: BLE001 - scheduler away: its tasks are cancelled with it
            log.warning("job %s: could not set its cancel event", job_id)

    def partial(self, job_id: str, state: Running) -> dict[str, Any] | None:
        """The partial result of job ``job_id`` from what of ``state`` has come back so far."""
        with self.state.lock:
            done = dict(state.results)
        return partial_result(job_id, state, done, self.state.fit)

    def draw_partial_figures(self, job_id: str, result: dict[str, Any]) -> None:
        """Draw the sweep figures of a partial result and add them to its (ended) job."""
        try:
            figures = sweep_figure_bytes(result["cases"], result["fit"])
        except Exception:  # noqa: BLE001 - the numbers matter more than the pictures
            log.exception("job %s: sweep figures of the finished cases", job_id)
            return
        if figures:
            self.store.add_figures(job_id, figures)
