"""Handing cases to Dask: the jobs this runner has claimed wait for the dispatcher thread, which
submits all that have gathered (up to DISPATCH_BATCH) off the request path, in as few Client.map
calls as it can (one scheduler update for many tasks). A case that cannot be handed over (the
scheduler away) is marked lost: the watchdog hands it over again once the scheduler is back.

The costliest cases go first, as in the local sweep runner (fmu/studies/cost.py), so that one slow
case of a sweep does not finish it alone with every other worker idle. Each case's estimated cost
gives it a level, one per factor of two (:func:`cost_level`; 0 for the linear method and for a case
whose cost cannot be estimated). A batch's calls go the costliest level first and in their order of
arrival within a level, each level in one Client.map at that level as its Dask priority, so that the
scheduler also runs them before the cheaper tasks of earlier batches that still wait. A batch whose
cases are all of one level (single-case jobs of one kind of spec, as the service's throughput relies
on) is still one Client.map."""

from __future__ import annotations

import itertools
import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from flexswim.fmu.model.schema import Spec
from flexswim.fmu.studies.cost import estimated_cost

from .running import RunnerState, Running

log = logging.getLogger("flexswim.service")

DISPATCH_BATCH = 256  # jobs handed to Dask in one Client.map at most

# (job id, its Running) of a job to hand over.
Batch = list[tuple[str, Running]]
# Told of each future made, once it is recorded: (job id, case, future).
OnFuture = Callable[[str, int, Any], None]
# One case to hand over: (job id, its Running, the case).
Call = tuple[str, Running, int]


class Dispatcher:
    """Submits the cases of claimed jobs with ``task`` (settings.task), each with the time limit of one
    case; ``on_future`` is told of each future (to collect its result when it is done)."""

    def __init__(self, state: RunnerState, task: Callable[..., Any], time_limit: float, on_future: OnFuture):
        self.state, self.task, self.time_limit, self.on_future = state, task, time_limit, on_future
        self._pending: deque[tuple[str, Running]] = deque()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="flexswim-dispatch", daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """Wake the thread (to see that the runner is stopping)."""
        self._wake.set()

    def run(self, job_id: str, state: Running) -> None:
        """Hand job ``job_id`` (in the runner's table already) to the dispatcher thread. Not started
        (as in the runner tests): it is handed over at once."""
        if self._thread is None:
            self.dispatch([(job_id, state)])
            return
        self._pending.append((job_id, state))
        self._wake.set()

    def _loop(self) -> None:
        """The dispatcher thread: hand the jobs queued by :meth:`run` to Dask, as many as have
        gathered (up to DISPATCH_BATCH) at a time, until the runner stops."""
        closing = self.state.closing
        while not closing.is_set():
            self._wake.wait(1.0)
            self._wake.clear()
            while self._pending and not closing.is_set():
                batch: Batch = []
                while self._pending and len(batch) < DISPATCH_BATCH:
                    batch.append(self._pending.popleft())
                try:
                    self.dispatch(batch)
                except Exception:  # noqa: BLE001 - the thread must live; the jobs are retried as lost
                    log.exception("dispatching %d job(s)", len(batch))
                    self.mark_lost(batch)

    def mark_lost(self, batch: Batch) -> None:
        """The cases of these jobs that have no future are lost: the watchdog submits them again."""
        with self.state.lock:
            for _, state in batch:
                state.lost.update(i for i in range(len(state.cases)) if i not in state.futures)
        self.state.lost.set()

    def dispatch(self, batch: Batch) -> None:
        """Submit every case of the jobs in ``batch`` that are still this runner's (a job cancelled
        or let go while it waited is skipped), the costliest first: one Client.map per cost level,
        at that level's priority (module docstring). If the scheduler cannot be reached, the cases
        not handed over yet are marked lost: the watchdog submits them once it is back."""
        jobs = self.state.jobs
        with self.state.lock:
            calls: list[Call] = [
                (job_id, state, i)
                for job_id, state in batch
                if jobs.get(job_id) is state
                for i in range(len(state.cases))
                if i not in state.futures
            ]
        if not calls:
            return
        # The costliest level first; within a level the job and case order (a sort is stable): the
        # estimate is a relative measure, and costs within a factor of two are not told apart (two
        # jobs of 20 and 60 periods that the estimate puts 0.5 % apart keep their order of arrival).
        # A job's cases, read without the lock, do not change.
        levels = sorted(
            ((cost_level(case_cost(call[1].cases[call[2]])), call) for call in calls), key=lambda c: -c[0]
        )
        stamp = time.time_ns()
        for level, group in itertools.groupby(levels, key=lambda c: c[0]):
            if not self._submit([call for _, call in group], level, stamp):
                self.mark_lost(batch)
                return

    def _submit(self, calls: list[Call], priority: int, stamp: int) -> bool:
        """Hand ``calls`` over in one Client.map at ``priority``, record their futures and tell
        on_future of each; False if the scheduler cannot be reached (nothing recorded)."""
        try:
            client = self.state.client
            if client is None:
                raise RuntimeError("not connected to a Dask scheduler")
            futures = client.map(
                self.task,
                [job_id for job_id, _, _ in calls],
                [i for _, _, i in calls],
                [json.dumps(state.cases[i]["spec"]) for _, state, i in calls],
                [_figures(state, i) for _, state, i in calls],
                [self.time_limit] * len(calls),
                key=[f"flexswim-{job_id}-{i}-{stamp}" for job_id, _, i in calls],
                pure=False,
                priority=priority,
            )
        except Exception:  # noqa: BLE001 - disconnected: the watchdog submits them once connected
            jobs = len({job_id for job_id, _, _ in calls})
            log.warning("%d job(s): the scheduler cannot be reached; submitting once it is back", jobs)
            return False
        with self.state.lock:
            for (_, state, i), fut in zip(calls, futures, strict=True):
                state.futures[i] = fut
        for (job_id, _, i), fut in zip(calls, futures, strict=True):
            self.on_future(job_id, i, fut)
        return True


def case_cost(case: dict[str, Any]) -> float:
    """The estimated cost of one case (fmu/studies/cost.py) from its spec; 0 where it cannot be
    estimated (a spec that does not parse, a cost that is not a finite positive number): such a case
    is not kept from being handed over, it only goes last."""
    try:
        value = estimated_cost(Spec.model_validate(case["spec"]))
    except Exception:  # noqa: BLE001 - an estimate only orders the cases
        log.debug("no cost estimate for a case; dispatched at level 0", exc_info=True)
        return 0.0
    return value if math.isfinite(value) and value > 0 else 0.0


def cost_level(cost: float) -> int:
    """The Dask priority of a case of cost ``cost``: one level per factor of two, 0 for a cost
    below 2 (the linear method's 0 included), the costliest highest."""
    return int(math.log2(cost)) if cost >= 2 else 0


def _figures(state: Running, case: int) -> bool | str:
    """The task's ``figure`` argument for a case: a simulation's figure and time series (True), and
    its wake's animation ("animate") when the job asked for one; nothing for a sweep's case."""
    if state.kind != "simulation":
        return False
    return "animate" if state.cases[case].get("animate") else True
