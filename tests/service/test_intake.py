"""The intake (flexswim.service.intake): submissions stored in batches by one thread. The exact
reference of each test is the store's own rows (what SQLite holds after the batch), the calls the
store and the runner received, and the answers each submission got."""

from __future__ import annotations

import asyncio
import sqlite3
import threading

import pytest
from flexswim.service.intake import Intake
from flexswim.service.models import job_key, validate_job
from flexswim.service.problems import Problem
from flexswim.service.settings import Settings
from flexswim.service.store import JobStore


def _job(amplitude: float):
    """A submission's job, as the route gets it (validated against the default settings)."""
    return validate_job({"kind": "simulation", "spec": {"gait": {"amplitude": amplitude}}}, Settings())


class _Runner:
    def __init__(self) -> None:
        self.told: list[list[str]] = []

    def submit_many(self, jobs: list[dict]) -> None:
        self.told.append([j["id"] for j in jobs])


class _CountingStore(JobStore):
    """A store that records the size of each create_many batch."""

    def __init__(self, path) -> None:
        super().__init__(path)
        self.batches: list[int] = []

    def create_many(self, jobs, max_active=None):
        self.batches.append(len(jobs))
        return super().create_many(jobs, max_active)


def _submit_together(intake: Intake, store: JobStore, jobs: list, who: str = "") -> list:
    """Submit ``jobs`` at once from one event loop while the store's lock is held, so the intake's
    first batch waits for it and the rest queue up behind: each submission's answer or exception."""

    async def main() -> list:
        store._lock.acquire()
        try:
            tasks = [asyncio.ensure_future(intake.submit(job, who)) for job in jobs]
            await asyncio.sleep(0.2)  # every task has queued its submission by now
        finally:
            store._lock.release()
        return await asyncio.gather(*tasks, return_exceptions=True)

    return asyncio.run(main())


@pytest.fixture
def store(tmp_path):
    store = _CountingStore(tmp_path / "jobs.sqlite3")
    yield store
    store.close()


def test_submissions_that_arrive_together_are_stored_in_one_transaction_and_told_in_one_message(store):
    runner = _Runner()
    intake = Intake(store, runner, None)
    intake.start()
    try:
        jobs = [_job(0.1 + 0.01 * i) for i in range(20)] + [_job(0.1)]  # the last one repeats the first
        answers = _submit_together(intake, store, jobs)
    finally:
        intake.stop()
    # The first batch alone or with a few (taken before the others queued), then all the rest.
    assert sum(store.batches) == 21 and len(store.batches) <= 2
    assert all(isinstance(a, tuple) for a in answers), answers
    created = [job for job, made in answers if made]
    assert len(created) == 20
    assert answers[-1][1] is False and answers[-1][0]["id"] == answers[0][0]["id"]  # same body, same job
    rows, total = store.list(limit=100)
    assert total == 20
    assert {r["id"] for r in rows} == {j["id"] for j in created}
    for (job, _), sent in zip(answers, jobs, strict=True):  # each answer is the row stored for its body
        assert store.get(job["id"])["key"] == job_key(sent.normalised())
    assert [i for batch in runner.told for i in batch] == [j["id"] for j in created]  # all, in order
    assert len(runner.told) == len(store.batches)  # one message per batch


def test_the_queue_limit_holds_within_a_batch(store):
    intake = Intake(store, _Runner(), 3)
    intake.start()
    try:
        answers = _submit_together(intake, store, [_job(0.1 + 0.01 * i) for i in range(5)])
    finally:
        intake.stop()
    refused = [a for a in answers if isinstance(a, Problem)]
    assert [a[1] for a in answers[:3]] == [True, True, True]
    assert len(refused) == 2 and all(p.status == 503 and "3 jobs queued" in p.detail for p in refused)
    assert store.count_active() == 3


def test_a_failed_batch_is_stored_one_at_a_time_each_with_its_own_answer(store, monkeypatch):
    # A trigger refuses one body's insert: the batch's transaction fails, so nothing of it is stored;
    # then each submission alone: the others are created, the refused one gets the store's error.
    bad = job_key(_job(0.13).normalised())
    store._db.execute(
        f"CREATE TRIGGER refuse BEFORE INSERT ON jobs WHEN NEW.key = '{bad}' "
        "BEGIN SELECT RAISE(ABORT, 'refused by the test'); END"
    )
    with pytest.raises(sqlite3.IntegrityError):  # all or none
        store.create_many([("simulation", {"n": 1}, "ok", ""), ("simulation", {"n": 2}, bad, "")])
    assert store.list()[1] == 0
    store.batches.clear()
    intake = Intake(store, _Runner(), None)
    intake.start()
    try:
        answers = _submit_together(intake, store, [_job(0.1 + 0.01 * i) for i in range(5)])
    finally:
        intake.stop()
    assert isinstance(answers[3], sqlite3.IntegrityError)
    assert [a[1] for i, a in enumerate(answers) if i != 3] == [True] * 4
    assert store.list()[1] == 4


def test_an_error_of_one_body_answers_that_submission_only(store, monkeypatch):
    jobs = [_job(0.1), _job(0.2), _job(0.3)]
    broken = jobs[1]

    def fails():
        raise ValueError("this body cannot be normalised")

    object.__setattr__(broken, "normalised", fails)
    intake = Intake(store, _Runner(), None)
    intake.start()
    try:
        answers = _submit_together(intake, store, jobs)
    finally:
        intake.stop()
    assert isinstance(answers[1], ValueError)
    assert answers[0][1] is True and answers[2][1] is True
    assert store.list()[1] == 2


def test_stopping_answers_every_submission_waiting_and_refuses_later_ones(store):
    intake = Intake(store, _Runner(), None)
    intake.start()

    async def main() -> tuple[list, bool, object]:
        store._lock.acquire()
        tasks = [asyncio.ensure_future(intake.submit(_job(0.1), ""))]
        for _ in range(1000):  # until the intake has taken the first one and waits for the store
            if store.batches:
                break
            await asyncio.sleep(0.01)
        tasks += [asyncio.ensure_future(intake.submit(_job(0.11 + 0.01 * i), "")) for i in range(4)]
        await asyncio.sleep(0.1)  # four more wait in the queue
        stopping = threading.Thread(target=intake.stop)
        stopping.start()  # asked to stop with a batch still to take
        await asyncio.sleep(0.1)
        store._lock.release()
        answers = await asyncio.gather(*tasks, return_exceptions=True)
        await asyncio.to_thread(stopping.join, 10)
        try:
            await intake.submit(_job(0.25), "")
        except Problem as exc:
            return answers, stopping.is_alive(), exc
        return answers, stopping.is_alive(), None

    answers, still_stopping, late = asyncio.run(main())
    assert [a[1] for a in answers] == [True] * 5
    assert store.batches == [1, 4]
    assert store.list()[1] == 5
    assert not still_stopping  # the intake's thread ended once nothing was left to answer
    assert isinstance(late, Problem) and late.status == 503 and "stopping" in late.detail
