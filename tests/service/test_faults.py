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
from pathlib import Path

import httpx
import psutil
import pytest
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import run
from flexswim.service.store import JobStore
from support.server import FAST, _free_port, _log, _start, _stop, _wait, _wait_healthy

pytestmark = [pytest.mark.slow, pytest.mark.faults]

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


def _kill_the_worker_of_a_running_job(http, proc, spec: dict) -> tuple[str, psutil.Process]:
    """Submit spec, wait until it runs, SIGKILL the (one) worker running it: (job id, the worker)."""
    job = http.post("/v1/jobs", json={"kind": "simulation", "spec": spec}).json()
    _wait_progress(http, job["id"], 0.05)
    (worker,) = _workers(proc)
    worker.kill()
    return job["id"], worker


def _reference(spec: dict) -> dict:
    return run(Spec.model_validate(spec)).document()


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
            job_id, worker = _kill_the_worker_of_a_running_job(http, proc, long_spec)
            assert http.get("/healthz").status_code == 200
            job = _wait(http, job_id, timeout=60)
            assert job["status"] == "succeeded", job["error"]
            assert job["result"]["St"] == reference["St"] and job["result"]["U"] == reference["U"]
            (replacement,) = _workers(proc)  # the nanny started a new worker
            assert replacement.pid != worker.pid
            other = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
            assert _wait(http, other["id"])["status"] == "succeeded"
    finally:
        _stop(proc)
    assert _integrity(tmp_path / "jobs.sqlite3") == "ok"


def test_a_job_whose_worker_dies_beyond_the_retry_limit_fails_with_the_reason(tmp_path, long_reference):
    long_spec, _ = long_reference
    port = _free_port()
    # Dask's retry limit: a task whose worker dies more than this many times is given up (default 3).
    env = {"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}
    proc = _start(tmp_path / "jobs.sqlite3", port, env=env)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            _wait_healthy(http, proc)
            job_id, _ = _kill_the_worker_of_a_running_job(http, proc, long_spec)
            job = _wait(http, job_id, timeout=30)
            assert job["status"] == "failed" and "KilledWorker" in job["error"], job["error"]
            assert http.get("/healthz").status_code == 200
            other = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
            assert _wait(http, other["id"], timeout=30)["status"] == "succeeded", _log(proc)[-3000:]
    finally:
        _stop(proc)
    assert _integrity(tmp_path / "jobs.sqlite3") == "ok"


def test_external_scheduler_stopped_and_restarted_while_jobs_wait(tmp_path, long_reference):
    from support.devcluster import ProcessCluster

    long_spec, reference = long_reference
    port = _free_port()
    with ProcessCluster(workers=1, log_dir=tmp_path / "dask") as cluster:
        proc = _start(tmp_path / "jobs.sqlite3", port, env={"FLEXSWIM_SCHEDULER": cluster.address})
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
                _wait_healthy(http, proc)
                running = http.post("/v1/jobs", json={"kind": "simulation", "spec": long_spec}).json()
                waiting = [
                    http.post(
                        "/v1/jobs",
                        json={"kind": "simulation", "spec": {"gait": {"amplitude": a}, "numerics": FAST}},
                    ).json()["id"]
                    for a in (0.13, 0.15)
                ]
                _wait_progress(http, running["id"], 0.05)
                cluster.kill_scheduler()
                cluster.kill_workers()
                time.sleep(2)
                assert http.get("/healthz").status_code == 200  # the service keeps answering
                assert http.get(f"/v1/jobs/{waiting[0]}").json()["status"] in ("queued", "running")
                cluster.start_scheduler()
                cluster.add_worker()
                jobs = [_wait(http, j, timeout=90) for j in (running["id"], *waiting)]
                assert [j["status"] for j in jobs] == ["succeeded"] * 3, [j["error"] for j in jobs]
                assert jobs[0]["result"]["St"] == reference["St"]  # rerun from scratch, same numbers
                assert http.get("/healthz").json()["workers"] == 1
        finally:
            _stop(proc)
    assert _integrity(tmp_path / "jobs.sqlite3") == "ok"


TESTS = Path(__file__).resolve().parents[1]  # tests/, where support/ lives


def _inject(**settings: str) -> dict:
    """Environment for a server whose settings name functions in tests/faulty.py."""
    env = {"PYTHONPATH": os.pathsep.join(p for p in (str(TESTS), os.environ.get("PYTHONPATH", "")) if p)}
    return env | {f"FLEXSWIM_{k.upper()}": v for k, v in settings.items()}


def _integrity(db) -> str:
    store = JobStore(db)
    try:
        return store.integrity_check()
    finally:
        store.close()


def test_a_case_that_raises_or_returns_nonfinite_numbers_fails_with_the_reason(tmp_path):
    from support.faulty import NONFINITE_AMPLITUDE, RAISE_AMPLITUDE

    port = _free_port()
    proc = _start(tmp_path / "jobs.sqlite3", port, env=_inject(task="support.faulty:by_amplitude"))
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            _wait_healthy(http, proc)

            def spec(a):
                return {"gait": {"amplitude": a}, "numerics": FAST}

            raised = http.post("/v1/jobs", json={"kind": "simulation", "spec": spec(RAISE_AMPLITUDE)}).json()
            nonfinite = http.post(
                "/v1/jobs", json={"kind": "simulation", "spec": spec(NONFINITE_AMPLITUDE)}
            ).json()
            cases = [spec(RAISE_AMPLITUDE), spec(NONFINITE_AMPLITUDE), spec(0.1), spec(0.11)]
            sweep = http.post("/v1/jobs", json={"kind": "sweep", "cases": cases}).json()
            raised, nonfinite, sweep = (_wait(http, j["id"], timeout=60) for j in (raised, nonfinite, sweep))
            assert (
                raised["status"] == "failed" and "RuntimeError: injected: this case raised" in raised["error"]
            )
            assert nonfinite["status"] == "failed"
            assert "non-finite numbers in the result (St, U)" in nonfinite["error"]
            text = http.get(f"/v1/jobs/{nonfinite['id']}").text
            assert "NaN" not in text and "Infinity" not in text  # strict JSON: null, not NaN
            assert sweep["status"] == "succeeded", sweep["error"]
            c = sweep["result"]["cases"]
            assert not c[0]["converged"] and "injected" in c[0]["failure"]
            assert not c[1]["converged"] and "non-finite" in c[1]["failure"] and c[1]["St"] is None
            assert c[2]["converged"] and c[3]["converged"]
            assert sweep["result"]["fit"]["n_cases"] == 4 and sweep["result"]["fit"]["n_used"] == 2
            ok = http.post("/v1/jobs", json={"kind": "simulation", "spec": spec(0.12)}).json()
            assert _wait(http, ok["id"])["status"] == "succeeded"
    finally:
        _stop(proc)
    assert _integrity(tmp_path / "jobs.sqlite3") == "ok"


def test_server_sigkill_during_a_sweep_fit(tmp_path):
    db, port = tmp_path / "jobs.sqlite3", _free_port()
    marker = tmp_path / "fit-started"
    env = _inject(fit="support.faulty:slow_fit") | {"FLEXSWIM_TEST_FIT_MARKER": str(marker)}
    proc = _start(db, port, env=env)
    base = f"http://127.0.0.1:{port}"
    with httpx.Client(base_url=base, timeout=10) as http:
        _wait_healthy(http, proc)
        cases = [{"gait": {"amplitude": a}, "numerics": FAST} for a in (0.1, 0.12)]
        job = http.post("/v1/jobs", json={"kind": "sweep", "cases": cases}).json()
        t0 = time.monotonic()
        while not marker.exists():
            assert time.monotonic() - t0 < 60, "the fit never started"
            time.sleep(0.05)
    _sigkill(proc)  # in the middle of the fit: both cases computed, nothing written
    proc = _start(db, port)  # the real fit this time
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
            done = _wait(http, job["id"], timeout=60)
            assert done["status"] == "succeeded" and done["result"]["fit"]["n_used"] == 2
    finally:
        _stop(proc)
    store = JobStore(db)
    try:
        assert store.integrity_check() == "ok" and store.get(job["id"])["attempts"] == 2
    finally:
        store.close()


def test_server_sigkill_during_submissions_keeps_every_accepted_job(tmp_path):
    import threading

    from support.loadtest import tiny_job

    db, port = tmp_path / "jobs.sqlite3", _free_port()
    base = f"http://127.0.0.1:{port}"
    proc = _start(db, port)
    with httpx.Client(base_url=base, timeout=10) as http:
        _wait_healthy(http, proc)
    accepted: list[str] = []
    failed: list[str] = []

    def submit(k: int) -> None:
        with httpx.Client(base_url=base, timeout=10) as http:
            for i in range(10_000):
                try:
                    r = http.post("/v1/jobs", json=tiny_job(k * 100_000 + i))
                except httpx.HTTPError as exc:  # the server is gone: this one was not accepted
                    failed.append(type(exc).__name__)
                    return
                if r.status_code == 202:
                    accepted.append(r.json()["id"])

    threads = [threading.Thread(target=submit, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    time.sleep(2.0)
    _sigkill(proc)
    for t in threads:
        t.join(timeout=30)
    assert len(accepted) > 20 and len(failed) == 4
    proc = _start(db, port)
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
            from support.loadtest import wait_until_idle

            # A condition, with a deadline only against a hang: how many jobs were accepted in the 2 s,
            # and so how long they take to run, depends on the machine and its load (120 s ran out
            # once on a loaded machine; 75 s is usual here).
            wait_until_idle(base, timeout=600)
            statuses = {http.get(f"/v1/jobs/{j}").json()["status"] for j in accepted}
            assert statuses == {"succeeded"}
            total = http.get("/v1/jobs", params={"limit": 1}).json()["total"]
            assert len(accepted) <= total <= len(accepted) + 4  # at most the 4 in flight besides
    finally:
        _stop(proc)
    assert _integrity(db) == "ok"


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs for the store (a real full file system); skipped where the test may not mount one
    (it needs root). A read-only disk cannot be made this way: a file system with files open for
    writing cannot be remounted read-only (EBUSY)."""
    import subprocess

    mnt = tmp_path / "disk"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _remount(mnt, options: str) -> None:
    import subprocess

    subprocess.run(["mount", "-o", f"remount,{options}", str(mnt)], check=True, capture_output=True)


def test_a_full_store_answers_503_and_keeps_every_accepted_job(tmp_path, small_disk):
    from support.loadtest import tiny_job, wait_until_idle

    db, port = small_disk / "jobs.sqlite3", _free_port()
    base = f"http://127.0.0.1:{port}"
    proc = _start(db, port, log=tmp_path / "server.log")
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
            accepted, refused, free = [], [], []
            for i in range(3000):  # 20-30 kB a job with its result and time series: full long before
                r = http.post("/v1/jobs", json=tiny_job(i))
                if r.status_code == 202:
                    accepted.append(r.json()["id"])
                    continue
                disk = os.statvfs(small_disk)
                free.append(disk.f_bavail * disk.f_frsize)
                assert r.status_code == 503 and r.headers["content-type"].startswith(
                    "application/problem+json"
                )
                assert "store" in r.json()["detail"] and int(r.headers["retry-after"]) > 0
                refused.append(i)
                if len(refused) >= 3:
                    break
            # Refused because the disk is full, not before: at the first refusal less than a tenth of
            # it was left (0 bytes, measured), and jobs had been accepted until then.
            assert refused and accepted and free[0] < 100_000, (len(accepted), free, _log(proc)[-2000:])
            assert http.get("/healthz").status_code == 200
            assert http.get(f"/v1/jobs/{accepted[0]}").status_code == 200  # reads still work

            _remount(small_disk, "size=64m")  # room again: the kept results are written
            wait_until_idle(base, timeout=600)  # a condition; the deadline only against a hang
            assert {http.get(f"/v1/jobs/{j}").json()["status"] for j in accepted} == {"succeeded"}

            assert http.get("/v1/jobs", params={"limit": 1}).json()["total"] == len(accepted)
    finally:
        _stop(proc)
    assert _integrity(db) == "ok"


def test_a_read_only_store_serves_reads_answers_503_to_writes_and_keeps_every_job(tmp_path, small_disk):
    long_spec = {"body": {"mass": 80.0}, "numerics": LONG}
    _remount(small_disk, "size=16m")
    db, port = small_disk / "jobs.sqlite3", _free_port()
    base = f"http://127.0.0.1:{port}"
    proc = _start(db, port, log=tmp_path / "server-1.log")
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
            done = _wait(
                http,
                http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()["id"],
            )
            running = http.post("/v1/jobs", json={"kind": "simulation", "spec": long_spec}).json()["id"]
            queued = http.post(
                "/v1/jobs",
                json={"kind": "simulation", "spec": {"gait": {"amplitude": 0.16}, "numerics": FAST}},
            ).json()["id"]
            _wait_progress(http, running, 0.05)
    finally:
        _stop(proc)  # a clean stop: its files are closed, so the disk can be remounted read-only
    _remount(small_disk, "ro")
    proc = _start(db, port, log=tmp_path / "server-2.log")
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
            assert http.get("/healthz").json()["store"] == "read-only"
            assert http.get(f"/v1/jobs/{done['id']}").json()["result"] == done["result"]
            assert http.get("/v1/jobs").json()["total"] == 3
            # A body it holds (live) is still answered: deduplication reads, it does not write.
            again = http.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}})
            assert again.status_code == 202 and again.json()["id"] == done["id"], again.text
            assert again.json()["deduplicated"] is True
            for r in (
                http.post(
                    "/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST | {"max_periods": 7}}}
                ),
                http.post(f"/v1/jobs/{queued}/cancel"),
                http.delete(f"/v1/jobs/{done['id']}"),
            ):
                assert r.status_code == 503 and "readonly" in r.json()["detail"], r.text
                assert int(r.headers["retry-after"]) > 0
    finally:
        _stop(proc)
    _remount(small_disk, "rw")
    proc = _start(db, port, log=tmp_path / "server-3.log")
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
            assert http.get("/healthz").json()["store"] == "ok"
            assert {_wait(http, j, timeout=60)["status"] for j in (running, queued)} == {"succeeded"}
            assert http.get("/v1/jobs").json()["total"] == 3
    finally:
        _stop(proc)
    assert _integrity(db) == "ok"
