"""A bounded load test on loopback (service/loadtest.py): 8 clients make a fixed 240 requests,
submissions, status polls and events listeners, while a sweep runs, against a service whose queue
holds 20 jobs (so that the configured 503 is met). Pass: no 5xx but the configured 503, no transport
error, and every accepted job in the store once, ended. Throughput and latencies under load are
benchmarks (docs/BENCHMARKS.md), not asserted."""

from __future__ import annotations

import httpx
import pytest
from flexswim.service.store import JobStore
from support import loadtest
from support.server import FAST, _free_port, _start, _stop, _wait, _wait_healthy

pytestmark = [pytest.mark.slow, pytest.mark.faults]


def test_mixed_load_during_a_sweep_loses_nothing(tmp_path):
    db, port = tmp_path / "jobs.sqlite3", _free_port()
    url = f"http://127.0.0.1:{port}"
    proc = _start(db, port, env={"FLEXSWIM_MAX_QUEUED": "20"})
    try:
        with httpx.Client(base_url=url, timeout=10) as http:
            _wait_healthy(http, proc)
            # About 3 s a case, 12 s in all on the one worker: longer than the load, so the queue fills.
            slow = FAST | {"max_periods": 100, "tolerance": 1e-12}
            cases = [{"gait": {"amplitude": 0.05 + 0.01 * i}, "numerics": slow} for i in range(4)]
            sweep = http.post("/v1/jobs", json={"kind": "sweep", "cases": cases}).json()["id"]
            report = loadtest.mixed(url, requests=240, clients=8, hold=0.3)
            summary = report.summary()
            assert summary["server_errors"] == 0, summary
            for kind, tally in summary["by_kind"].items():
                assert not tally["transport_errors"], (kind, tally)
            submits = summary["by_kind"]["submit"]
            assert set(submits["statuses"]) == {202, 503}, summary  # the queue was met, and only that
            assert submits["statuses"][202] == summary["accepted_jobs"] >= 19  # 20 with the sweep
            assert set(summary["by_kind"]["status"]["statuses"]) == {200}, summary
            assert summary["by_kind"]["events"]["statuses"] == {200: summary["by_kind"]["events"]["count"]}
            loadtest.wait_until_idle(url, timeout=120)
            assert _wait(http, sweep)["status"] == "succeeded"
    finally:
        _stop(proc)
    store = JobStore(db)
    try:
        jobs, total = store.list(limit=10_000)
        assert total == summary["accepted_jobs"] + 1  # every accepted job, once, and the sweep
        assert {j["id"] for j in jobs} >= set(report.accepted)
        assert {j["status"] for j in jobs} == {"succeeded"}
        assert store.integrity_check() == "ok"
    finally:
        store.close()


def test_the_light_load_generator_speaks_the_same_http(tmp_path):
    """loadtest's raw HTTP/1.1 client (the benchmark's light load generator) against a live server:
    the same answers as httpx gives, on kept-alive connections, and the jobs run."""
    db, port = tmp_path / "jobs.sqlite3", _free_port()
    url = f"http://127.0.0.1:{port}"
    proc = _start(db, port)
    try:
        with httpx.Client(base_url=url, timeout=10) as http:
            _wait_healthy(http, proc)
            summary = loadtest.latency(url, clients=2, rounds=3, client="raw").summary()
            assert summary["by_kind"]["submit"]["statuses"] == {202: 6}, summary
            assert summary["by_kind"]["status"]["statuses"] == {200: 6}, summary
            assert summary["accepted_jobs"] == 6 and summary["client_cpu_ms_per_request"] > 0
            loadtest.wait_until_idle(url, timeout=120)
            jobs = http.get("/v1/jobs").json()["items"]
            assert len(jobs) == 6 and {j["status"] for j in jobs} == {"succeeded"}
    finally:
        _stop(proc)
