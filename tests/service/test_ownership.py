"""Several service processes on one job store: leases (flexswim.service.store, .runner).

Fast tests drive the store directly, or two Runners on one store file with a stand-in for the Dask
client (each Runner with its own store connection, as two processes have), so that which server
submits what is seen exactly. The slow ones start real `flexswim serve` processes. No test relies on
timing: expired leases are made by writing an expiry in the past, not by waiting for one.
"""

from __future__ import annotations

import json
import socket
import sqlite3
import subprocess
import sys
import time
from contextlib import closing

import httpx
import pytest
from flexswim.service.models import job_key, normalise_body
from flexswim.service.store import JobStore
from support.devcluster import runner_processes
from support.runners import LINEAR, close, expire_leases, flush, make_runner, new_job, real_result
from support.server import FAST, _free_port, _log, _start, _stop, _wait, _wait_healthy, wait_status

# -- the store -----------------------------------------------------------------------------------------
OLD_SCHEMA = """
CREATE TABLE jobs (
    id TEXT PRIMARY KEY, kind TEXT NOT NULL, status TEXT NOT NULL, body TEXT NOT NULL, key TEXT NOT NULL,
    owner TEXT NOT NULL DEFAULT '', progress REAL NOT NULL DEFAULT 0, created_at TEXT NOT NULL,
    started_at TEXT, finished_at TEXT, result TEXT, error TEXT, attempts INTEGER NOT NULL DEFAULT 0
);
"""


def test_a_store_without_lease_columns_gets_them_and_its_running_job_is_claimable(tmp_path):
    db = tmp_path / "old.sqlite3"
    body = normalise_body({"kind": "simulation", "spec": LINEAR})
    with closing(sqlite3.connect(db)) as raw, raw:  # a store written before leases, its job left running
        raw.executescript(OLD_SCHEMA)
        raw.execute(
            "INSERT INTO jobs (id, kind, status, body, key, created_at, started_at, attempts) "
            "VALUES ('old', 'simulation', 'running', ?, ?, ?, ?, 1)",
            (json.dumps(body), job_key(body), "2026-01-01T00:00:00Z", "2026-01-01T00:00:01Z"),
        )
    store = JobStore(db)
    try:
        with closing(sqlite3.connect(db)) as raw, raw:
            columns = {r[1] for r in raw.execute("PRAGMA table_info(jobs)")}
        assert {"lease_owner", "lease_expires"} <= columns
        assert [j["id"] for j in store.claimable("s1")] == ["old"]
        job = store.claim("old", "s1", 30.0, max_attempts=3)
        assert job["status"] == "queued" and job["lease_owner"] == "s1" and job["attempts"] == 2
        assert store.get("old")["body"] == body  # the old row reads as before
    finally:
        store.close()
    JobStore(db).close()  # opening it again (columns there already) changes nothing


def test_of_two_servers_claiming_one_job_exactly_one_gets_it_and_one_attempt_is_counted(tmp_path):
    db = tmp_path / "jobs.sqlite3"
    a, b = JobStore(db), JobStore(db)  # two connections, as two processes have
    try:
        job = new_job(a)
        assert a.claim(job["id"], "A", 30.0)["lease_owner"] == "A"
        assert b.claim(job["id"], "B", 30.0) is None
        assert b.claimable("B") == [] and a.claimable("A") == []  # held: nobody may claim it
        assert b.get(job["id"])["attempts"] == 1
        assert b.mark_progress(job["id"], 0.0, "B") is False  # writes of a non-holder change nothing
        assert b.finish(job["id"], "succeeded", result={}, server="B") is False
        assert a.mark_progress(job["id"], 0.0, "A") and a.get(job["id"])["status"] == "running"
    finally:
        a.close()
        b.close()


def test_mark_progress_marks_running_and_raises_progress_in_one_write(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        job = new_job(store)
        store.claim(job["id"], "A", 30.0)
        assert store.mark_progress(job["id"], 0.3, "B") is False  # not the holder: nothing changes
        assert store.get(job["id"])["status"] == "queued"
        assert store.mark_progress(job["id"], 0.3, "A")
        first = store.get(job["id"])
        assert first["status"] == "running" and first["progress"] == 0.3 and first["started_at"]
        assert store.mark_progress(job["id"], 0.2, "A")  # never lowers it, keeps started_at
        again = store.get(job["id"])
        assert again["progress"] == 0.3 and again["started_at"] == first["started_at"]
        store.finish(job["id"], "succeeded", result={}, server="A")
        assert store.mark_progress(job["id"], 0.9, "A") is False  # an ended job stays as it ended
        assert store.get(job["id"])["status"] == "succeeded"
    finally:
        store.close()


def test_renew_extends_only_the_servers_own_live_leases_and_names_them(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        mine, other, done = (new_job(store, {"body": {"mass": m}} | LINEAR) for m in (10.0, 20.0, 30.0))
        store.claim(mine["id"], "A", 30.0)
        store.claim(other["id"], "B", 30.0)
        store.claim(done["id"], "A", 30.0)
        store.finish(done["id"], "succeeded", result={"converged": True}, server="A")
        expire_leases(store.path, mine["id"])
        assert store.renew("A", 30.0) == {mine["id"]}
        assert store.get(mine["id"])["lease_expires"] > time.time()  # renewed: no longer claimable
        assert store.claimable("B") == []
        store.finish(mine["id"], "cancelled", error="cancelled by request")  # by any server
        assert store.renew("A", 30.0) == set()
    finally:
        store.close()


def test_a_dead_server_on_this_host_loses_its_jobs_before_its_lease_expires(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        job = new_job(store)
        gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
        dead_pid = int(gone.stdout)
        with closing(sqlite3.connect(store.path)) as raw, raw:  # a server of this host, exited
            raw.execute(
                "INSERT INTO servers (id, host, pid, started_at, seen_at) VALUES ('A', ?, ?, 'then', ?)",
                (socket.gethostname(), dead_pid, time.time()),
            )
        store.register_server("B")  # this process: alive
        store.claim(job["id"], "A", 30.0)  # a valid lease of the dead server
        assert store.claimable("B") == []
        dead = store.dead_servers()
        assert dead == ["A"]
        job = store.claim(job["id"], "B", 30.0, max_attempts=3, dead=dead)
        assert job["lease_owner"] == "B" and job["attempts"] == 2
    finally:
        store.close()


def test_a_job_that_was_running_through_max_attempts_is_failed_not_claimed(tmp_path):
    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        job = new_job(store)
        for server in ("A", "B"):
            store.claim(job["id"], server, 30.0, max_attempts=2)
            store.mark_progress(job["id"], 0.0, server)
            expire_leases(store.path, job["id"])  # its server died while it ran
        job = store.claim(job["id"], "C", 30.0, max_attempts=2)
        assert job["status"] == "failed" and job["attempts"] == 2
        assert "gave up after 2 attempts" in job["error"]
    finally:
        store.close()


# -- two runners on one store ------------------------------------------------------------------------
def test_a_job_submitted_through_one_server_runs_once_while_the_other_takes_over_nothing(tmp_path):
    db = tmp_path / "jobs.sqlite3"
    a, b = make_runner(db), make_runner(db)
    try:
        a.recover()
        job = new_job(a.store)
        a.submit(job)
        (fut,) = a.client.submitted
        a.collector.progress(job["id"], 0, 0.1)
        flush(a)
        started = a.store.get(job["id"])["started_at"]
        b.recover()  # the second server's start-up, then its heartbeats
        b.heartbeat_once()
        a.heartbeat_once()
        assert b.client.submitted == []
        fut.finish(real_result(fut.spec_json))
        flush(a)
        done = b.store.get(job["id"])  # read through the other server's connection
        assert done["status"] == "succeeded" and done["result"]["converged"] is True
        assert done["attempts"] == 1 and done["started_at"] == started
        assert {s["id"] for s in b.store.servers()} == {a.server_id, b.server_id}
    finally:
        close(a, b)


def test_a_lease_that_expires_is_taken_over_and_the_old_holder_writes_nothing(tmp_path):
    db = tmp_path / "jobs.sqlite3"
    a, b = make_runner(db), make_runner(db)
    try:
        a.recover()
        b.recover()
        job = new_job(a.store)
        a.submit(job)
        a.collector.progress(job["id"], 0, 0.3)
        flush(a)
        (old,) = a.client.submitted
        expire_leases(db, job["id"])  # server A stalled past its lease (no heartbeat)
        b.heartbeat_once()
        (new,) = b.client.submitted
        taken = b.store.get(job["id"])
        assert taken["lease_owner"] == b.server_id and taken["attempts"] == 2
        assert taken["status"] == "queued" and taken["progress"] == 0  # run again from the start
        a.heartbeat_once()  # A wakes up: it holds the job no more and lets go of it
        assert old.cancelled() and job["id"] not in a.state.jobs
        assert a.cancel_events == []  # a taken-over job's shared cancel event is left alone
        old.finish({"converged": True, "St": 1.0})  # a late result of A's run: not written
        flush(a)
        assert b.store.get(job["id"])["status"] == "queued"
        new.finish(real_result(new.spec_json))
        flush(b)
        done = a.store.get(job["id"])
        assert done["status"] == "succeeded" and done["attempts"] == 2 and done["result"]["St"] != 1.0
    finally:
        close(a, b)


def test_a_clean_stop_releases_the_servers_jobs_to_the_other_at_once(tmp_path):
    db = tmp_path / "jobs.sqlite3"
    a, b = make_runner(db), make_runner(db)
    try:
        a.recover()
        b.recover()
        job = new_job(a.store)
        a.submit(job)
        a.stop()  # releases its lease: no waiting for it to expire
        assert b.store.get(job["id"])["lease_owner"] == ""
        b.heartbeat_once()
        assert [f.job_id for f in b.client.submitted] == [job["id"]]
        assert a.server_id not in {s["id"] for s in b.store.servers()}
    finally:
        a.store.close()
        close(b)


def test_a_busy_port_fails_before_the_store_or_dask_is_touched(tmp_path, monkeypatch, capsys):
    from flexswim.clients.cli import main
    from flexswim.fmu.studies import sweep

    db = tmp_path / "jobs.sqlite3"
    store = JobStore(db)
    job = new_job(store)
    store.mark_progress(job["id"], 0.0)  # left running by a previous process
    before = store.get(job["id"])
    store.close()
    started = []
    monkeypatch.setattr(sweep, "dask_client", lambda *a, **k: started.append(a) or 1 / 0)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code = main(["serve", "--port", str(port), "--db", str(db), "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2 and started == []
    assert err.count("\n") == 1 and f"127.0.0.1:{port} is already in use" in err, err
    store = JobStore(db)
    try:
        assert store.get(job["id"]) == before  # attempts, started_at, status and lease as they were
        assert store.servers() == []
    finally:
        store.close()


# -- real servers --------------------------------------------------------------------------------------
# About 3 s of work: periods that cannot reach the tolerance (time to kill its server).
LONG = {"panels": 10, "steps_per_period": 20, "max_periods": 90, "tolerance": 1e-12}


def _server_of(db, pid: int) -> str:
    """The server id of `flexswim serve` process ``pid``: that of its job runner (the runner process,
    a child of it, by default; the process itself with runner = inline)."""
    pids = {pid, *(c.pid for c in runner_processes(pid))}
    store = JobStore(db)
    try:
        (server,) = [s["id"] for s in store.servers() if s["pid"] in pids]
        return server
    finally:
        store.close()


@pytest.mark.slow
def test_two_servers_on_one_store_run_a_running_job_once_and_both_answer(tmp_path):
    from support.server import ENDLESS

    db = tmp_path / "jobs.sqlite3"
    pa, pb = _free_port(), _free_port()
    env = {"FLEXSWIM_LEASE": "3"}  # heartbeats every second: B's takeover scans run while A works
    a = _start(db, pa, env=env, log=tmp_path / "a.log")
    b = None
    try:
        with (
            httpx.Client(base_url=f"http://127.0.0.1:{pa}", timeout=10) as ha,
            httpx.Client(base_url=f"http://127.0.0.1:{pb}", timeout=10) as hb,
        ):
            _wait_healthy(ha, a)
            job = ha.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": ENDLESS}}).json()
            running = wait_status(ha, job["id"], "running")
            b = _start(db, pb, env=env, log=tmp_path / "b.log")  # a second server on the same store
            _wait_healthy(hb, b)
            other = hb.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
            assert _wait(ha, other["id"], timeout=60)["status"] == "succeeded"  # B's job, read on A
            time.sleep(2.0)  # two of B's heartbeats: a takeover, if there were one, would be done
            seen = hb.get(f"/v1/jobs/{job['id']}").json()
            assert seen["status"] == "running" and seen["started_at"] == running["started_at"]
            assert ha.get(f"/v1/jobs/{job['id']}").json()["started_at"] == running["started_at"]
            server_a, server_b = _server_of(db, a.pid), _server_of(db, b.pid)
            cancelled = hb.post(f"/v1/jobs/{job['id']}/cancel")  # through the server not running it
            assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
            assert ha.get(f"/v1/jobs/{job['id']}").json()["status"] == "cancelled"
    finally:
        for proc in (a, b):
            if proc is not None:
                _stop(proc)
    store = JobStore(db)
    try:
        ran, fast = store.get(job["id"]), store.get(other["id"])
        assert ran["attempts"] == 1 and ran["lease_owner"] == server_a
        assert fast["attempts"] == 1 and fast["lease_owner"] == server_b
        assert store.integrity_check() == "ok"
    finally:
        store.close()


@pytest.mark.slow
def test_the_job_of_a_killed_server_is_taken_over_by_the_other(tmp_path):
    import os
    import signal

    import psutil

    db = tmp_path / "jobs.sqlite3"
    pa, pb = _free_port(), _free_port()
    env = {"FLEXSWIM_LEASE": "3"}  # a heartbeat a second: the takeover comes within about a second
    a = _start(db, pa, env=env, log=tmp_path / "a.log")
    b = _start(db, pb, env=env, log=tmp_path / "b.log")
    try:
        with (
            httpx.Client(base_url=f"http://127.0.0.1:{pa}", timeout=10) as ha,
            httpx.Client(base_url=f"http://127.0.0.1:{pb}", timeout=10) as hb,
        ):
            _wait_healthy(ha, a)
            _wait_healthy(hb, b)
            job = ha.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": LONG}}).json()
            wait_status(hb, job["id"], "running")
            children = psutil.Process(a.pid).children(recursive=True)
            os.kill(a.pid, signal.SIGKILL)  # server A dies with its workers: its lease is left behind
            a.wait(timeout=10)
            for child in children:
                child.kill()
            done = _wait(hb, job["id"], timeout=90)
            assert done["status"] == "succeeded", (done["error"], _log(b)[-2000:])
    finally:
        for proc in (a, b):
            if proc.poll() is None:
                _stop(proc)
    store = JobStore(db)
    try:
        assert store.get(job["id"])["attempts"] == 2  # claimed by A, then once by B
    finally:
        store.close()
