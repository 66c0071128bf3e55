"""Submissions, stored in batches by one thread of the API process (the intake).

A submission waits for the SQLite write lock, which the job runner holds whenever it writes
progress or a result (20-30 kB of time series a job). Taken once per submission, that lock was the
largest part of a submission's latency while the workers compute (docs/BENCHMARKS.md, "the runner in
its own process"), and each hop of a submission to a thread pool cost a wake-up of its own. So the
submission route hands its job to the intake and awaits the answer: the intake's thread takes every
submission waiting, stores them all in one transaction (:meth:`.store.JobStore.create_many`: one
lock taken for the batch), tells the runner of the new jobs in one message, and answers the batch
with one call onto the event loop. Under light load a batch is one submission; under a burst it is
the submissions that arrived while the one before was being written, so the lock is taken less
often the more there are.

A batch is stored whole or not at all. If its transaction fails (the disk is full, say), its
submissions are stored again one at a time, so that each gets its own answer: created, or the
store's error for it alone. An error normalising one body answers that one only. Nothing is
accepted that is not in the store: each answer is given after its transaction has committed.
"""

from __future__ import annotations

import asyncio
import logging
import sqlite3
import threading
from collections import deque
from collections.abc import Sequence
from typing import Protocol

from .job_repository import Created, NewJob
from .models import Job, job_key
from .problems import RETRY_AFTER, Problem
from .rows import JobRow
from .store import JobStore

log = logging.getLogger("flexswim.service")

# A submission's answer: (job, created), or the exception its client gets.
Answer = tuple[JobRow, bool] | BaseException
# A submission waiting: its job, its owner, and where to answer it.
Waiting = tuple[Job, str, asyncio.AbstractEventLoop, "asyncio.Future[tuple[JobRow, bool]]"]


class Submits(Protocol):
    """What the intake needs of the runner: to be told of the jobs created."""

    def submit_many(self, jobs: Sequence[JobRow]) -> None: ...


class Intake:
    """One thread storing the submissions of the API process (see the module's text). ``runner``:
    the app's runner (:class:`.runner.Runner` or :class:`.runner_process.RunnerProcess`), told of
    each job created; ``max_queued``: the queue limit, checked by each job's INSERT."""

    def __init__(self, store: JobStore, runner: Submits, max_queued: int | None):
        self.store, self.runner, self.max_queued = store, runner, max_queued
        self._waiting: deque[Waiting] = deque()
        self._lock = threading.Lock()  # the waiting queue against closing
        self._wake = threading.Event()
        self._closing = False
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._serve, name="flexswim-intake", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Answer every submission waiting, then stop the thread (a later one gets a 503)."""
        with self._lock:
            self._closing = True
        self._wake.set()
        if self._thread is not None:
            self._thread.join()

    async def submit(self, job: Job, who: str) -> tuple[JobRow, bool]:
        """(job, created): the live job this body names, or a new one, stored and handed to the
        runner. Problem 503 if the queue is full or the service is stopping; the store's own error
        (sqlite3.Error, a 503 to the client) if it cannot write."""
        loop = asyncio.get_running_loop()
        answer: asyncio.Future[tuple[JobRow, bool]] = loop.create_future()
        with self._lock:
            if self._closing:
                raise Problem(
                    503, "the service is stopping; retry later", headers={"Retry-After": str(RETRY_AFTER)}
                )
            self._waiting.append((job, who, loop, answer))
        self._wake.set()
        return await answer

    # -- the intake thread -------------------------------------------------------------------------
    def _serve(self) -> None:
        while True:
            with self._lock:
                batch = list(self._waiting)
                self._waiting.clear()
                closing = self._closing
            if batch:
                answers: list[Answer]
                try:
                    answers = self._store(batch)
                except Exception as exc:  # noqa: BLE001 - a bug must answer its batch, not hang it
                    log.exception("intake: a batch of %d submissions", len(batch))
                    answers = [exc] * len(batch)
                self._answer(batch, answers)
                continue
            if closing:  # and nothing waits: a later submission is refused by submit()
                return
            self._wake.wait()  # set by each submission (one made after the check above included)
            self._wake.clear()

    def _store(self, batch: list[Waiting]) -> list[Answer]:
        """Per submission of ``batch``: (job, created), or the exception to raise to its client."""
        answers: list[Answer | None] = [None] * len(batch)
        todo: list[tuple[int, NewJob]] = []  # (index, (kind, body, key, owner))
        for i, (job, who, _, _) in enumerate(batch):
            try:
                body = job.normalised()
                key = job_key(body)
                if self.store.read_only:  # it answers the jobs it holds; the insert below refuses others
                    found = self.store.find(key, who)
                    if found is not None:
                        answers[i] = (found, False)
                        continue
            except Exception as exc:  # noqa: BLE001 - this submission's error, for it alone
                answers[i] = exc
                continue
            todo.append((i, (body["kind"], body, key, who)))
        if not todo:
            return _answered(answers)
        made: list[Created | sqlite3.Error]
        try:
            made = list(self.store.create_many([item for _, item in todo], max_active=self.max_queued))
        except sqlite3.Error:  # each one alone: its own answer, created or the store's error
            made = []
            for _, item in todo:
                try:
                    made.append(self.store.create(*item, max_active=self.max_queued))
                except sqlite3.Error as exc:
                    made.append(exc)
        created: list[JobRow] = []
        for (i, _), outcome in zip(todo, made, strict=True):
            if isinstance(outcome, Exception):
                answers[i] = outcome
                continue
            found, new = outcome
            if found is None:
                answers[i] = Problem(
                    503,
                    f"{self.max_queued} jobs queued or running; retry later",
                    headers={"Retry-After": str(RETRY_AFTER)},
                )
            else:
                answers[i] = (found, new)
                if new:
                    created.append(found)
        if created:
            try:
                self.runner.submit_many(created)
            except Exception:  # noqa: BLE001 - stored, so answered; a dead runner's successor takes them
                log.exception("intake: telling the runner of %d new jobs", len(created))
        return _answered(answers)

    @staticmethod
    def _answer(batch: list[Waiting], answers: list[Answer]) -> None:
        """Answer each submission on its event loop: one call per loop for the whole batch."""
        by_loop: dict[asyncio.AbstractEventLoop, list[Delivery]] = {}
        for (_, _, loop, future), answer in zip(batch, answers, strict=True):
            by_loop.setdefault(loop, []).append((future, answer))
        for loop, pairs in by_loop.items():
            try:
                loop.call_soon_threadsafe(_deliver, pairs)
            except RuntimeError:  # that loop has closed: its requests are gone
                pass


# A submission's future and its answer.
Delivery = tuple["asyncio.Future[tuple[JobRow, bool]]", Answer]


def _answered(answers: list[Answer | None]) -> list[Answer]:
    """Every submission's answer (each is given one: a slot left empty would be a bug, answered so)."""
    return [RuntimeError("intake: no answer") if a is None else a for a in answers]


def _deliver(pairs: list[Delivery]) -> None:
    for future, answer in pairs:
        if future.done():  # the request was cancelled (its client left); the job stands if stored
            continue
        if isinstance(answer, BaseException):
            future.set_exception(answer)
        else:
            future.set_result(answer)
