"""The job store's bookkeeping that saves a submission its reads: the active count the triggers keep,
and the job a creation returns without reading it back. Each is compared with what SQLite itself says
(a count of the rows, the row read back)."""

from __future__ import annotations

import sqlite3

from flexswim.service.store import JobStore


def _counted(path) -> int:
    with sqlite3.connect(path) as db:
        return db.execute("SELECT count(*) FROM jobs WHERE status IN ('queued', 'running')").fetchone()[0]


def test_the_active_count_follows_every_transition_and_is_recounted_at_opening(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    store, other = JobStore(path), JobStore(path)  # two servers on one store
    try:
        ids = [store.create("simulation", {"n": i}, f"k{i}")[0]["id"] for i in range(5)]
        assert store.create("simulation", {"n": 0}, "k0")[1] is False  # a duplicate adds nothing
        other.lease_new_jobs("other")
        ids.append(other.create("simulation", {"n": 5}, "k5")[0]["id"])
        assert store.count_active() == other.count_active() == _counted(path) == 6
        store.mark_progress(ids[0], 0.0)
        store.mark_progress(ids[1], 0.5)  # queued -> running: still active
        assert store.count_active() == _counted(path) == 6
        store.finish(ids[0], "succeeded", result={"St": 0.3})
        other.finish(ids[1], "failed", error="x")
        store.finish(ids[2], "cancelled")
        assert store.finish(ids[2], "failed") is False  # a late write changes nothing
        assert store.count_active() == _counted(path) == 3
        assert store.delete(ids[0]) and not store.delete(ids[3])  # only ended jobs are deleted
        assert store.count_active() == _counted(path) == 3
        assert not store.requeue(ids[3])  # only a running job goes back to queued
        store.mark_progress(ids[4], 0.0)
        assert store.requeue(ids[4])  # running -> queued: still active
        assert store.count_active() == _counted(path) == 3
    finally:
        store.close()
        other.close()
    with sqlite3.connect(path) as db:  # a count gone wrong (say, written by hand) ...
        db.execute("UPDATE counts SET n = 99 WHERE name = 'active'")
    store = JobStore(path)  # ... is recounted when the store is opened
    try:
        assert store.count_active() == _counted(path) == 3
    finally:
        store.close()


def test_a_created_job_is_the_row_as_stored(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        body = {"kind": "sweep", "x": [1, 2.5]}
        for server in (None, "srv"):
            store.lease_new_jobs(server)
            job, created = store.create("sweep", body, f"key-{server}", owner="ann")
            assert created
            assert job == store.get(job["id"], owner="ann")  # every column, the same values and types
            again, created = store.create("sweep", body, f"key-{server}", owner="ann")
            assert not created and again == job
    finally:
        store.close()


def test_a_job_finished_before_its_first_progress_event_has_started_at_and_a_cancelled_one_not(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        done, _ = store.create("simulation", {"n": 1}, "a")
        dropped, _ = store.create("simulation", {"n": 2}, "b")
        assert store.finish(done["id"], "succeeded", result={"St": 0.3})  # straight from queued
        assert store.finish(dropped["id"], "cancelled")
        done, dropped = store.get(done["id"]), store.get(dropped["id"])
        assert done["started_at"] is not None and done["started_at"] <= done["finished_at"]
        assert dropped["started_at"] is None and dropped["finished_at"] is not None
    finally:
        store.close()


def test_a_creation_over_the_queue_limit_is_refused_by_the_insert_itself(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    store, other = JobStore(path), JobStore(path)  # the limit holds across servers on one store
    try:
        first = [store.create("simulation", {"n": i}, f"k{i}", max_active=3)[0] for i in range(2)]
        assert other.create("simulation", {"n": 2}, "k2", max_active=3)[1] is True  # 3rd of 3
        assert store.create("simulation", {"n": 3}, "k3", max_active=3) == (None, False)  # full
        assert _counted(path) == 3
        again, created = other.create("simulation", {"n": 0}, "k0", max_active=3)  # full, but live
        assert not created and again["id"] == first[0]["id"]
        store.finish(first[1]["id"], "succeeded", result={"St": 0.3})  # one ends: room for one
        assert store.create("simulation", {"n": 3}, "k3", max_active=3)[1] is True
        assert other.create("simulation", {"n": 4}, "k4", max_active=3) == (None, False)
        assert _counted(path) == 3
    finally:
        store.close()
        other.close()
