"""Helpers of the tests that talk to a live `flexswim serve` (tests/service, tests/clients)."""

from __future__ import annotations

import contextlib
import subprocess
import time
from collections.abc import Iterator

import httpx

from .devcluster import free_port, service_log, start_service, wait_healthy

FAST = {"panels": 10, "steps_per_period": 20, "max_periods": 20, "tolerance": 1e-2}
# Steady state cannot be reached at this tolerance: the run goes on until it is cancelled.
ENDLESS = {"panels": 10, "steps_per_period": 20, "max_periods": 5000, "tolerance": 1e-12}
PROBLEM = "application/problem+json"
PNG = b"\x89PNG\r\n\x1a\n"


_free_port = free_port
_log = service_log


def _start(db, port: int, env: dict | None = None, log=None) -> subprocess.Popen:
    """`flexswim serve` with one worker; env: extra FLEXSWIM_*/DASK_* settings for this server only;
    its output goes to ``log`` (default: beside the store)."""
    return start_service(db, port, env=env, log=log, workers=1)


def _wait_healthy(http: httpx.Client, proc: subprocess.Popen, timeout: float = 30.0) -> None:
    wait_healthy(str(http.base_url), proc, timeout)


@contextlib.contextmanager
def serving(db, env: dict | None = None, workers: int = 1, timeout: float = 10.0):
    """A healthy `flexswim serve` (``workers`` workers, the store ``db``, the extra settings ``env``)
    on a free port: (an httpx client of it, its process); the server stops on exit."""
    port = _free_port()
    proc = start_service(db, port, env=env, workers=workers)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=timeout) as http:
            _wait_healthy(http, proc)
            yield http, proc
    finally:
        _stop(proc)


@contextlib.contextmanager
def live_server(db, timeout: float = 10.0) -> Iterator[httpx.Client]:
    """A healthy `flexswim serve` (one worker, the store ``db``) on a free port, as an httpx client
    of it; the server stops on exit."""
    with serving(db, timeout=timeout) as (http, _):
        yield http


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _wait(
    http: httpx.Client, job_id: str, statuses=("succeeded", "failed", "cancelled"), timeout=30.0
) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        job = http.get(f"/v1/jobs/{job_id}").json()
        if job["status"] in statuses:
            return job
        time.sleep(0.1)
    raise TimeoutError(f"job {job_id} still {job['status']}")


def wait_status(http: httpx.Client, job_id: str, status: str, timeout: float = 60.0) -> dict:
    """The job once it has ``status``; it must stay queued or running until then."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        job = http.get(f"/v1/jobs/{job_id}").json()
        if job["status"] == status:
            return job
        assert job["status"] in ("queued", "running"), job
        time.sleep(0.05)
    raise TimeoutError(f"job {job_id} never {status}")
