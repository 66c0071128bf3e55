"""The job runner in a process of its own (flexswim.service.runner_process, the default of
`flexswim serve`): messages are never dropped or reordered, the runner restarts when it dies and
stops when its API process dies, a cancelled sweep keeps its finished cases across the two
processes, and the inline runner still serves. The live tests start real `flexswim serve` processes.
"""

from __future__ import annotations

import os
import select
import signal
import threading
import time

import psutil
import pytest
from flexswim.service.runner_process import RunnerProcess
from flexswim.service.settings import Settings
from flexswim.service.store import JobStore
from support.devcluster import runner_processes
from support.server import ENDLESS, FAST, _log, _wait, serving, wait_status

LINEAR = {"numerics": {"method": "linear"}}


class _PipeProcess:
    """What RunnerProcess needs of a runner's Popen: a stdin (the write end of a pipe we read)."""

    def __init__(self):
        read, write = os.pipe()
        os.set_blocking(write, False)
        self.stdin, self.read_fd = os.fdopen(write, "wb", buffering=0), read


def test_messages_a_full_pipe_cannot_take_wait_and_arrive_whole_in_order(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    link = RunnerProcess(store, Settings(db=tmp_path / "jobs.sqlite3"))
    link._proc = fake = _PipeProcess()
    sender = threading.Thread(target=link._send_backlog, daemon=True)
    sender.start()
    try:
        ids = [f"{i:032x}" for i in range(4000)]  # 4000 x 35 bytes: twice what a pipe holds (64 kB)
        for i, job_id in enumerate(ids):
            if i % 2:
                link.submit_many([{"id": job_id}])
            else:
                link._tell(f"c {job_id}\n".encode())  # what cancel() sends once the store has it
        assert link._backlog, "the pipe took everything: the test did not fill it"
        received = b""
        expected = b"".join((b"r " if i % 2 else b"c ") + j.encode() + b"\n" for i, j in enumerate(ids))
        deadline = time.monotonic() + 30
        while len(received) < len(expected) and time.monotonic() < deadline:
            received += os.read(fake.read_fd, 1 << 16)  # as the runner reads: the sender catches up
        assert received == expected
        _wait_for(lambda: not link._backlog, 5, "the sender to drop what it wrote")  # written, then dropped
    finally:
        link._closing.set()
        link._send_wake.set()
        sender.join(timeout=5)
        store.close()


def test_a_batch_of_new_jobs_is_told_in_writes_the_pipe_takes_whole(tmp_path):
    # The intake tells the runner of a batch's jobs at once: as few writes as possible, each at most
    # PIPE_BUF bytes (written whole or not at all) and made of whole lines, all of them in order.
    store = JobStore(tmp_path / "jobs.sqlite3")
    link = RunnerProcess(store, Settings(db=tmp_path / "jobs.sqlite3"))
    link._proc = fake = _PipeProcess()
    writes: list[bytes] = []
    told = link._tell
    link._tell = lambda data: (writes.append(data), told(data))
    try:
        ids = [f"{i:032x}" for i in range(300)]  # 300 x 35 bytes: 3 writes of at most 117 lines
        link.submit_many([{"id": i} for i in ids])
        assert [len(w) for w in writes] == [117 * 35, 117 * 35, 66 * 35]
        assert all(len(w) <= select.PIPE_BUF and w.endswith(b"\n") for w in writes)
        assert os.read(fake.read_fd, 1 << 16) == b"".join(f"r {i}\n".encode() for i in ids)
        link.submit_many([])
        assert len(writes) == 3  # nothing to tell: no write
    finally:
        store.close()


def test_a_cancellation_the_runner_does_not_answer_is_made_in_the_store_and_told_to_it(tmp_path, monkeypatch):
    from flexswim.service import runner_process
    from support.runners import new_job

    monkeypatch.setattr(runner_process, "CANCEL_TIMEOUT", 0.2)
    store = JobStore(tmp_path / "jobs.sqlite3")
    link = RunnerProcess(store, Settings(db=tmp_path / "jobs.sqlite3"))
    link._proc = fake = _PipeProcess()  # a runner that reads nothing and answers nothing
    try:
        job = new_job(store)
        assert link.cancel(job["id"]) is True
        assert store.get(job["id"])["status"] == "cancelled"
        sent = os.read(fake.read_fd, 1 << 16)
        assert sent == f"x 0 {job['id']}\nc {job['id']}\n".encode()  # asked, then told
        assert link.cancel(job["id"]) is False  # ended: a second cancellation changes nothing
        assert not link._replies
    finally:
        store.close()


def test_the_runner_runs_each_job_created_claimed_by_it_once_and_no_cancelled_one(tmp_path):
    from support.runners import close, make_runner, new_job

    db = tmp_path / "jobs.sqlite3"
    runner, api = make_runner(db), JobStore(db)  # the runner's connection and the API process's
    try:
        runner.recover()  # registers it, as its start does
        api.lease_new_jobs(runner.server_id, 30.0)  # as RunnerProcess does once the runner is ready
        jobs = [new_job(api, {"gait": {"amplitude": 0.01 + 1e-4 * i}, **LINEAR}) for i in range(620)]
        ids = [j["id"] for j in jobs]
        assert api.finish(ids[7], "cancelled")  # cancelled before the runner read its message
        runner.run_held(ids)  # more than one SELECT's worth (500)
        runner.run_held(ids[:3])  # told again: nothing new
        for _ in range(100):  # the dispatcher thread hands them over
            if len(runner.client.submitted) >= 619:
                break
            time.sleep(0.05)
        submitted = [f.job_id for f in runner.client.submitted]
        assert sorted(submitted) == sorted(set(ids) - {ids[7]})
    finally:
        close(runner)
        api.close()


def _runner_child(api_pid: int) -> psutil.Process:
    (child,) = runner_processes(api_pid)
    return child


def _wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise TimeoutError(what)


@pytest.mark.slow
def test_a_killed_runner_process_is_restarted_and_takes_its_running_job_over(tmp_path):
    db = tmp_path / "jobs.sqlite3"
    with serving(db, env={"FLEXSWIM_LEASE": "3"}) as (http, proc):
        long = {"numerics": dict(FAST, max_periods=90, tolerance=1e-12)}  # about 3 s of work
        job = http.post("/v1/jobs", json={"kind": "simulation", "spec": long}).json()
        wait_status(http, job["id"], "running")
        runner = _runner_child(proc.pid)
        workers = runner.children(recursive=True)
        runner.kill()  # the runner dies (as by the OOM killer); its cluster with it
        for w in workers:
            w.kill()
        seen = _wait_for(
            lambda: (h := http.get("/healthz").json())["dask"] == "runner restarting" and h, 10, "restarting"
        )
        assert seen["workers"] == 0 and seen["status"] == "ok"  # the API process answers meanwhile
        done = _wait(http, job["id"], timeout=120)
        assert done["status"] == "succeeded", (done["error"], _log(proc)[-2000:])
        assert _runner_child(proc.pid).pid != runner.pid
        health = _wait_for(lambda: (h := http.get("/healthz").json())["workers"] == 1 and h, 30, "a worker")
        assert health["dask"] == "running"
        assert "the job runner process exited" in _log(proc)
    store = JobStore(db)
    try:
        assert store.get(job["id"])["attempts"] == 2  # run by the first runner, then by its successor
    finally:
        store.close()


@pytest.mark.slow
def test_the_runner_process_stops_with_its_api_process_and_releases_its_leases(tmp_path):
    db = tmp_path / "jobs.sqlite3"
    with serving(db) as (http, proc):
        job = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": ENDLESS}}).json()
        wait_status(http, job["id"], "running")
        runner = _runner_child(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the API process dies: no shutdown of its own
        proc.wait(timeout=10)
        runner.wait(timeout=60)  # the end of its stdin stops the runner
    store = JobStore(db)
    try:
        left = store.get(job["id"])
        assert left["status"] in ("queued", "running") and left["lease_owner"] == ""  # claimable at once
        assert store.servers() == []
    finally:
        store.close()


@pytest.mark.slow
def test_a_sweep_cancelled_through_the_api_process_keeps_the_cases_its_runner_finished(tmp_path):
    # Two workers: the endless case cannot hold up the linear ones.
    with serving(tmp_path / "jobs.sqlite3", workers=2) as (http, _):
        cases = [
            {"gait": {"amplitude": 0.1}, **LINEAR},
            {"gait": {"amplitude": 0.2}, **LINEAR},
            {"numerics": ENDLESS},
        ]
        job = http.post("/v1/jobs", json={"kind": "sweep", "cases": cases}).json()
        _wait_for(lambda: http.get(f"/v1/jobs/{job['id']}").json()["progress"] >= 2 / 3, 60, "2 cases done")
        cancelled = http.post(f"/v1/jobs/{job['id']}/cancel")
        assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
        # The runner cancelled it with its finished cases in the same write: the answer has them.
        result = cancelled.json()["result"]
        assert result["partial"] == {"cases_done": 2, "cases_total": 3}
        assert sorted(c["case"] for c in result["cases"]) == [0, 1]
        # Its endless case stopped: both workers are free for a new job at once.
        other = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
        assert _wait(http, other["id"], timeout=60)["status"] == "succeeded"


@pytest.mark.slow
def test_the_inline_runner_runs_a_job_in_the_api_process(tmp_path):
    db = tmp_path / "jobs.sqlite3"
    with serving(db, env={"FLEXSWIM_RUNNER": "inline"}) as (http, proc):
        assert runner_processes(proc.pid) == []
        job = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
        assert _wait(http, job["id"], timeout=60)["status"] == "succeeded"
        store = JobStore(db)
        try:
            (server,) = store.servers()
            assert server["pid"] == proc.pid and store.get(job["id"])["lease_owner"] == server["id"]
        finally:
            store.close()
