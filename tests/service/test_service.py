"""The REST service end to end: a real `flexswim serve` on a free loopback port, one worker, a
temporary job store; small, coarse numerics so every job takes about a second."""

from __future__ import annotations

import json
import time

import httpx
import pytest
from support.server import (
    ENDLESS,
    FAST,
    PNG,
    PROBLEM,
    _free_port,
    _start,
    _stop,
    _wait,
    _wait_healthy,
    live_server,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with live_server(tmp_path_factory.mktemp("service") / "jobs.sqlite3", timeout=10) as http:
        yield http


def test_the_root_is_the_web_page_with_a_link_to_the_api_docs(server):
    # GET / was 404, then a redirect to /docs; it is now the web page (tests/service/test_web.py).
    r = server.get("/", follow_redirects=False)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert '<script type="module" src="/web/app.js">' in r.text and 'href="/docs"' in r.text


def test_simulation_job_succeeds_with_result_fields(server):
    r = server.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}})
    assert r.status_code == 202
    job = r.json()
    assert r.headers["location"] == f"/v1/jobs/{job['id']}"
    assert job["status"] in ("queued", "running") and job["deduplicated"] is False
    job = _wait(server, job["id"])
    assert job["status"] == "succeeded", job["error"]
    assert job["progress"] == 1.0 and job["started_at"] and job["finished_at"]
    res = job["result"]
    for name in ("St", "Re", "Sw", "A_star", "U", "thrust", "drag", "periods", "converged", "residual"):
        assert name in res
    assert res["converged"] and 0.05 < res["St"] < 0.5
    assert res["spec"]["numerics"]["panels"] == 10 and res["version"]
    figures = server.get(f"/v1/jobs/{job['id']}/figures").json()
    assert figures["names"] == ["transient"]
    png = server.get(figures["urls"][0])
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content.startswith(PNG) and len(png.content) > 10_000


def test_same_body_answers_the_same_job(server):
    body = {"kind": "simulation", "spec": {"gait": {"amplitude": 0.15}, "numerics": FAST}}
    first = server.post("/v1/jobs", json=body).json()
    # The same spec with some defaults spelt out is the same job.
    body["spec"]["fluid"] = {"density": 1000.0}
    again = server.post("/v1/jobs", json=body)
    assert again.status_code == 202
    assert again.json()["id"] == first["id"] and again.json()["deduplicated"] is True
    listed = server.get("/v1/jobs", params={"limit": 500}).json()
    assert sum(j["id"] == first["id"] for j in listed["items"]) == 1


def test_sweep_of_cases_returns_cases_and_fit(server):
    # Three amplitudes: a fit from fewer than three points is refused (never a zero standard error).
    amplitudes = (0.05, 0.07, 0.09)
    cases = [{"gait": {"amplitude": a}, "numerics": FAST | {"max_periods": 30}} for a in amplitudes]
    job = server.post("/v1/jobs", json={"kind": "sweep", "cases": cases}).json()
    job = _wait(server, job["id"], timeout=45)
    assert job["status"] == "succeeded", job["error"]
    res = job["result"]
    assert [c["A_star"] for c in res["cases"]] == pytest.approx(list(amplitudes), rel=0.05)
    assert all(c["study"] == "vortex-drag" and c["converged"] for c in res["cases"])
    assert res["fit"]["n_cases"] == 3 and res["fit"]["p"]["n"] == 3
    names = server.get(f"/v1/jobs/{job['id']}/figures").json()["names"]
    assert {"st_vs_sw", "st_vs_astar"} <= set(names)
    png = server.get(f"/v1/jobs/{job['id']}/figures/st_vs_astar.png")
    assert png.status_code == 200 and png.content.startswith(PNG)


def test_figure_names_that_do_not_exist_are_404(server):
    job = server.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
    _wait(server, job["id"])
    base = f"/v1/jobs/{job['id']}/figures"
    for name in ("nope.png", "..%2F..%2Fetc%2Fpasswd.png", "%2E%2E.png", "Transient.png", "transient.svg"):
        r = server.get(f"{base}/{name}")
        assert r.status_code == 404 and r.headers["content-type"].startswith(PROBLEM), name
    assert "transient" in server.get(f"{base}/st_map.png").json()["detail"]  # says what there is
    assert server.get("/v1/jobs/nope/figures/transient.png").status_code == 404


def test_numerics_over_the_service_limits_are_422(server):
    for numerics, env in (
        ({"panels": 300}, "FLEXSWIM_MAX_PANELS"),
        ({"steps_per_period": 1000}, "FLEXSWIM_MAX_STEPS_PER_PERIOD"),
        ({"max_periods": 99999}, "FLEXSWIM_MAX_PERIODS"),
    ):
        r = server.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": numerics}})
        assert r.status_code == 422 and env in r.json()["detail"], r.text
        (name,) = numerics
        assert r.json()["errors"][0]["field"] == f"spec.numerics.{name}"
    r = server.post("/v1/jobs", json={"kind": "sweep", "cases": [{}, {"numerics": {"panels": 201}}]})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "cases.1.numerics.panels"


def test_invalid_spec_is_422_naming_the_field(server):
    r = server.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": {"panels": 2}}})
    assert r.status_code == 422 and r.headers["content-type"].startswith(PROBLEM)
    doc = r.json()
    assert doc["status"] == 422 and "numerics.panels" in doc["detail"]
    assert doc["errors"][0]["field"] == "spec.numerics.panels"
    r = server.post("/v1/jobs", json={"kind": "sweep", "cases": [{}, {"gait": {"amplitude": -1}}]})
    assert r.status_code == 422 and "cases.1" in r.json()["detail"] and "gait.amplitude" in r.json()["detail"]
    r = server.post("/v1/jobs", json={"kind": "sweep", "preset": "nope"})
    assert r.status_code == 422 and "preset" in r.json()["detail"]
    r = server.post("/v1/jobs", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.headers["content-type"].startswith(PROBLEM)


def test_unknown_job_is_404_problem(server):
    for r in (
        server.get("/v1/jobs/nope"),
        server.post("/v1/jobs/nope/cancel"),
        server.delete("/v1/jobs/nope"),
    ):
        assert r.status_code == 404 and r.headers["content-type"].startswith(PROBLEM)


def test_body_over_the_limit_is_413(server):
    r = server.post("/v1/jobs", content=b"x" * 1_100_000, headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.headers["content-type"].startswith(PROBLEM)


def test_cancel_running_job_frees_the_worker(server):
    job = server.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": ENDLESS}}).json()
    _wait(server, job["id"], statuses=("running",))
    assert server.delete(f"/v1/jobs/{job['id']}").status_code == 409  # not finished yet
    t0 = time.monotonic()
    r = server.post(f"/v1/jobs/{job['id']}/cancel")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert server.post(f"/v1/jobs/{job['id']}/cancel").status_code == 409
    # One worker: the next job can only start once the cancelled one has stopped.
    nxt = server.post(
        "/v1/jobs", json={"kind": "simulation", "spec": {"body": {"mass": 50.0}, "numerics": FAST}}
    )
    started = _wait(server, nxt.json()["id"], statuses=("running", "succeeded"), timeout=20)
    assert time.monotonic() - t0 < 2.0, "the worker was not free within 2 s of the cancel"
    assert started["started_at"] is not None
    done = _wait(server, nxt.json()["id"], timeout=20)
    assert done["status"] == "succeeded"
    assert server.delete(f"/v1/jobs/{job['id']}").status_code == 204
    assert server.get(f"/v1/jobs/{job['id']}").status_code == 404


def test_list_filters_and_presets(server):
    page = server.get("/v1/jobs", params={"status": "succeeded", "limit": 1}).json()
    assert page["limit"] == 1 and len(page["items"]) <= 1
    assert all(j["status"] == "succeeded" for j in page["items"])
    assert server.get("/v1/jobs", params={"status": "bogus"}).status_code == 422
    names = [p["name"] for p in server.get("/v1/presets").json()]
    assert names == ["vortex-drag", "pressure-drag", "skin-friction", "paper"]


def test_restart_resubmits_unfinished_jobs(tmp_path):
    from flexswim.service.models import job_key, normalise_body
    from flexswim.service.store import JobStore

    spec = {"numerics": FAST}

    body = normalise_body({"kind": "simulation", "spec": spec})
    store = JobStore(tmp_path / "jobs.sqlite3")
    left, _ = store.create("simulation", body, job_key(body))
    store.mark_progress(left["id"], 0.0)  # as if the service had died while it ran
    store.close()
    port = _free_port()
    proc = _start(tmp_path / "jobs.sqlite3", port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            _wait_healthy(http, proc)
            job = _wait(http, left["id"])
            assert job["status"] == "succeeded" and job["result"]["converged"]
    finally:
        _stop(proc)


def test_events_stream_of_a_cancelled_job(server):
    import threading

    body = {"kind": "simulation", "spec": {"body": {"mass": 70.0}, "numerics": ENDLESS}}
    job = server.post("/v1/jobs", json=body).json()
    _wait(server, job["id"], statuses=("running",))
    timer = threading.Timer(0.6, lambda: server.post(f"/v1/jobs/{job['id']}/cancel"))
    timer.start()
    events = []
    with server.stream("GET", f"/v1/jobs/{job['id']}/events", timeout=20) as r:
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if line.startswith("event: "):
                events.append([line[7:]])
            elif line.startswith("data: "):
                events[-1].append(json.loads(line[6:]))
    timer.join()
    assert events[0][0] == "status" and events[0][1]["status"] == "running"
    assert events[-1][0] == "status" and events[-1][1]["status"] == "cancelled"
    assert all(e[1]["status"] == "running" for e in events[:-1])


def test_queue_full_is_503_and_a_case_over_its_time_limit_fails_with_the_reason(tmp_path):
    port = _free_port()
    env = {"FLEXSWIM_MAX_QUEUED": "1", "FLEXSWIM_CASE_TIME_LIMIT": "1.5"}
    proc = _start(tmp_path / "jobs.sqlite3", port, env=env)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            _wait_healthy(http, proc)
            body = {"kind": "simulation", "spec": {"numerics": ENDLESS}}
            first = http.post("/v1/jobs", json=body).json()
            other = {"kind": "simulation", "spec": {"numerics": FAST}}
            r = http.post("/v1/jobs", json=other)
            assert r.status_code == 503 and r.headers["content-type"].startswith(PROBLEM)
            assert int(r.headers["retry-after"]) > 0
            assert http.post("/v1/jobs", json=body).json()["id"] == first["id"]  # a known job is no load
            done = _wait(http, first["id"], timeout=20)
            assert done["status"] == "failed" and "time limit of 1.5 s exceeded" in done["error"]
            # The queue has room again; the failed job's body runs anew and the failed record stays.
            again = http.post("/v1/jobs", json=body)
            assert again.status_code == 202 and again.json()["deduplicated"] is False
            assert again.json()["id"] != first["id"]
            assert http.get(f"/v1/jobs/{first['id']}").json()["status"] == "failed"
            rerun = _wait(http, again.json()["id"], timeout=20)  # every accepted job ends, with a reason
            assert rerun["status"] == "failed" and "time limit" in rerun["error"]
    finally:
        _stop(proc)
    from flexswim.service.store import JobStore

    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        assert store.integrity_check() == "ok"
    finally:
        store.close()


def test_hostile_bodies_get_a_clear_4xx_and_the_service_stays_healthy(server):
    deep = b"[" * 200_000 + b"]" * 200_000  # 400 kB: under the size limit, past any parser's stack
    cases = [
        (deep, "application/json", 422, "nested too deeply"),
        (
            b'{"kind": "simulation", "spec": {"gait": ' + b"[" * 50_000 + b"]" * 50_000 + b"}}",
            "application/json",
            422,
            "",
        ),
        (b'{"kind": "simulation"}', "text/plain", 415, "application/json"),
        (b'{"kind": "simulation"}', "", 415, "missing"),
        (b"kind=simulation", "application/x-www-form-urlencoded", 415, ""),
        (b'{"kind": "simulation", "spec": {"body": {"length": 1e400}}}', "application/json", 422, "finite"),
        (
            b'{"kind": "simulation", "spec": {"gait": {"amplitude": "0.1"}}}',
            "application/json",
            422,
            "string",
        ),
        (b'{"kind": "simulation", "spec": [1, 2]}', "application/json", 422, "spec"),
        (b'"just a string"', "application/json", 422, "object"),
        (b"\xff\xfe\x00", "application/json", 422, "JSON"),
        (b'{"kind": "sweep", "cases": []}', "application/json", 422, "cases"),
        (b'{"kind": "sweep", "preset": "paper", "quick": "yes"}', "application/json", 422, "quick"),
    ]
    for body, ctype, status, fragment in cases:
        headers = {"content-type": ctype} if ctype else {}
        r = server.post("/v1/jobs", content=body, headers=headers)
        assert r.status_code == status, (body[:60], r.status_code, r.text[:200])
        assert r.headers["content-type"].startswith(PROBLEM) and fragment in r.json()["detail"], r.text[:300]
    assert server.get("/healthz").status_code == 200
