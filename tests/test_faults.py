"""Faults: the server killed with SIGKILL while jobs are queued and running, a Dask worker killed while
it runs a job. A real `flexswim serve` (one worker) on a free loopback port; jobs of about 2 s.

What "nothing is lost" means here: every accepted job reaches a terminal state, the store holds each
job once, a job that had finished keeps its result, and a job that was run again gives the result a
clean run gives (the solver is deterministic: bit-identical).
"""

from __future__ import annotations

import os
import signal
import time

import httpx
import psutil
import pytest
from test_service import FAST, _free_port, _log, _start, _stop, _wait, _wait_healthy

from fmu.schema import Spec
from fmu.steady import run
from service.store import JobStore

# About 2 s of work: 60 periods that cannot reach the tolerance (a deterministic, unconverged result).
LONG = {"panels": 10, "steps_per_period": 20, "max_periods": 60, "tolerance": 1e-12}


def _workers(proc) -> list[psutil.Process]:
    """The server's Dask worker processes (spawned children; not multiprocessing's resource tracker)."""
    out = []
    for child in psutil.Process(proc.pid).children(recursive=True):
        cmd = " ".join(child.cmdline())
        if "spawn_main" in cmd and "resource_tracker" not in cmd:
            out.append(child)
    return out


def _sigkill(proc) -> None:
    """SIGKILL the server, then its orphaned workers (a real crash leaves them to the OS)."""
    children = psutil.Process(proc.pid).children(recursive=True)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    _, alive = psutil.wait_procs(children, timeout=3)
    for child in alive:
        child.kill()


def _wait_progress(http, job_id: str, at_least: float, timeout: float = 30.0) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        job = http.get(f"/v1/jobs/{job_id}").json()
        if job["status"] == "running" and job["progress"] >= at_least:
            return job
        assert job["status"] in ("queued", "running"), job
        time.sleep(0.05)
    raise TimeoutError(f"job {job_id} did not get to {at_least}")


def _reference(spec: dict) -> dict:
    return run(Spec.model_validate(spec))


@pytest.fixture(scope="module")
def long_reference():
    spec = {"body": {"mass": 90.0}, "numerics": LONG}
    return spec, _reference(spec)


def test_server_sigkill_with_jobs_queued_and_running_loses_nothing(tmp_path, long_reference):
    long_spec, reference = long_reference
    db = tmp_path / "jobs.sqlite3"
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    proc = _start(db, port)
    with httpx.Client(base_url=base, timeout=10) as http:
        _wait_healthy(http, proc)
        done = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
        done = _wait(http, done["id"])
        assert done["status"] == "succeeded"
        running = http.post("/v1/jobs", json={"kind": "simulation", "spec": long_spec}).json()
        queued = [
            http.post(
                "/v1/jobs", json={"kind": "simulation", "spec": {"gait": {"amplitude": a}, "numerics": FAST}}
            ).json()["id"]
            for a in (0.12, 0.14)
        ]
        sweep = http.post(
            "/v1/jobs",
            json={
                "kind": "sweep",
                "cases": [{"gait": {"amplitude": a}, "numerics": FAST} for a in (0.1, 0.11)],
            },
        ).json()["id"]
        _wait_progress(http, running["id"], 0.05)
        assert http.get(f"/v1/jobs/{queued[0]}").json()["status"] == "queued"
    _sigkill(proc)

    proc = _start(db, port)
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
            jobs = {j: _wait(http, j, timeout=60) for j in (done["id"], running["id"], *queued, sweep)}
            assert all(j["status"] == "succeeded" for j in jobs.values()), {
                k: j["error"] for k, j in jobs.items()
            }
            assert jobs[done["id"]]["result"] == done["result"]  # untouched by the restart
            again = jobs[running["id"]]["result"]
            for name in ("St", "U", "thrust", "drag", "periods", "residual"):
                assert again[name] == reference[name], name  # bit-identical to a clean run
            assert http.get("/v1/jobs", params={"limit": 500}).json()["total"] == 5
    finally:
        _stop(proc)
    store = JobStore(db)
    try:
        assert store.integrity_check() == "ok"
        attempts = {j["id"]: j["attempts"] for j in store.list(limit=500)[0]}
        assert attempts[done["id"]] == 1 and attempts[running["id"]] == 2
    finally:
        store.close()


def test_a_killed_worker_s_job_is_rerun_and_the_service_keeps_serving(tmp_path, long_reference):
    long_spec, reference = long_reference
    port = _free_port()
    proc = _start(tmp_path / "jobs.sqlite3", port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            _wait_healthy(http, proc)
            job = http.post("/v1/jobs", json={"kind": "simulation", "spec": long_spec}).json()
            _wait_progress(http, job["id"], 0.05)
            (worker,) = _workers(proc)
            worker.kill()
            assert http.get("/healthz").status_code == 200
            job = _wait(http, job["id"], timeout=60)
            assert job["status"] == "succeeded", job["error"]
            assert job["result"]["St"] == reference["St"] and job["result"]["U"] == reference["U"]
            (replacement,) = _workers(proc)  # the nanny started a new worker
            assert replacement.pid != worker.pid
            other = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
            assert _wait(http, other["id"])["status"] == "succeeded"
    finally:
        _stop(proc)


def test_a_job_whose_worker_dies_beyond_the_retry_limit_fails_with_the_reason(tmp_path, long_reference):
    long_spec, _ = long_reference
    port = _free_port()
    # Dask's retry limit: a task whose worker dies more than this many times is given up (default 3).
    env = {"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}
    proc = _start(tmp_path / "jobs.sqlite3", port, env=env)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            _wait_healthy(http, proc)
            job = http.post("/v1/jobs", json={"kind": "simulation", "spec": long_spec}).json()
            _wait_progress(http, job["id"], 0.05)
            (worker,) = _workers(proc)
            worker.kill()
            job = _wait(http, job["id"], timeout=30)
            assert job["status"] == "failed" and "KilledWorker" in job["error"], job["error"]
            assert http.get("/healthz").status_code == 200
            other = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
            assert _wait(http, other["id"], timeout=30)["status"] == "succeeded", _log(proc)[-3000:]
    finally:
        _stop(proc)
