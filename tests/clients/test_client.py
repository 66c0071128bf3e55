"""The Python client, the events stream and `flexswim submit/jobs` against a real `flexswim serve`
(free loopback port, one worker, temporary job store, coarse numerics: about a second a job)."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest
from flexswim.clients.cli import main
from flexswim.clients.client import AsyncClient, CaseResult, Client, FitValue, Job, ServiceError, SweepResult
from support.server import FAST, PNG, PROBLEM, _free_port, _start, _stop, _wait_healthy

pytestmark = pytest.mark.slow

TERMINAL = ("succeeded", "failed", "cancelled")


@pytest.fixture(scope="module")
def url(tmp_path_factory):
    db = tmp_path_factory.mktemp("client") / "jobs.sqlite3"
    port = _free_port()
    proc = _start(db, port)
    base = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
        yield base
    finally:
        _stop(proc)


def _spec(amplitude: float) -> dict:
    return {"gait": {"amplitude": amplitude}, "numerics": FAST}


def test_client_submit_and_wait(url):
    seen = []
    with Client(url) as c:
        job = c.submit_simulation(_spec(0.07))
        assert isinstance(job, Job) and job.kind == "simulation" and job.status in ("queued", "running")
        done = c.wait(job.id, timeout=30, progress=lambda f, s: seen.append((f, s)))
        assert done.status == "succeeded" and done.progress == 1.0, done.error
        assert 0.05 < done.result["St"] < 0.5 and done.result["converged"]
        assert seen and seen[-1] == (1.0, "succeeded")
        assert c.get(job.id).result["St"] == done.result["St"]
        sim = done.simulation  # the typed result
        assert isinstance(sim, CaseResult) and sim.St == done.result["St"] and sim.converged
        assert sim.Re == done.result["Re"] and sim.spec["numerics"]["panels"] == 10
        assert sim.model_extra["worker"].startswith("tcp://")  # keys beyond the model's fields
        with pytest.raises(ValueError):
            _ = done.sweep
        assert c.figures(job.id) == ["transient"] and c.figure(job.id, "transient")[:4] == b"\x89PNG"
        # Three amplitudes: the straight-line fit of p needs at least three points.
        sweep = c.wait(c.submit_sweep(cases=[_spec(0.08), _spec(0.085), _spec(0.09)]).id, timeout=60)
        assert isinstance(sweep.sweep, SweepResult) and [x.converged for x in sweep.sweep.cases] == [True] * 3
        p = sweep.sweep.constant("p")
        assert isinstance(p, FitValue) and p.n == 3 and p.value == sweep.result["fit"]["p"]["value"]
        assert sweep.sweep.constant("no-such-constant") is None
        again = c.submit_simulation(_spec(0.07))
        assert again.id == job.id and again.deduplicated is True
        assert job.id in [j.id for j in c.list(status="succeeded", limit=500)]
        c.delete(job.id)
        with pytest.raises(ServiceError) as err:
            c.get(job.id)
        assert err.value.status == 404


def test_async_client_submit_and_wait(url):
    async def go():
        async with AsyncClient(url) as c:
            job = await c.submit_simulation(_spec(0.075))
            done = await c.wait(job.id, timeout=30)
            listed = await c.list(limit=500)
            return done, listed

    done, listed = asyncio.run(go())
    assert done.status == "succeeded" and 0.05 < done.result["St"] < 0.5, done.error
    assert done.id in [j.id for j in listed]


def test_events_stream_ends_with_a_terminal_status(url):
    with Client(url) as c:
        job = c.submit_simulation(_spec(0.085))
        events = list(c.events(job.id, timeout=30))
    assert events and events[0][0] == "status"
    kind, last = events[-1]
    assert kind == "status" and last["status"] == "succeeded" and last["progress"] == 1.0
    assert last["id"] == job.id and set(last) == {"id", "status", "progress"}
    assert all(e[1]["status"] not in TERMINAL for e in events[:-1])
    progress = [d["progress"] for _k, d in events]
    assert progress == sorted(progress)
    # A finished job answers its status at once and ends; an unknown one is a 404 problem.
    with httpx.Client(base_url=url, timeout=10) as http:
        r = http.get(f"/v1/jobs/{job.id}/events")
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
        assert r.text.startswith("event: status\ndata: ") and '"succeeded"' in r.text
        r = http.get("/v1/jobs/nope/events")
        assert r.status_code == 404 and r.headers["content-type"].startswith(PROBLEM)


def test_bad_spec_raises_service_error_naming_the_field(url):
    with Client(url) as c, pytest.raises(ServiceError) as err:
        c.submit_simulation({"numerics": {"panels": 2}})
    assert err.value.status == 422 and "numerics.panels" in err.value.detail
    assert err.value.errors[0]["field"] == "spec.numerics.panels"


def test_cli_submit_wait_and_jobs(url, capsys):
    args = "--amplitude 0.08 --max-periods 20 --panels 10 --steps-per-period 20 --tolerance 0.01"
    assert main(["submit", *args.split(), "--wait", "--json", "--url", url]) == 0
    out = capsys.readouterr().out
    result = json.loads(out)
    assert out.count("\n") == 1 and 0.05 < result["St"] < 0.5
    assert result["spec"]["gait"]["amplitude"] == 0.08
    assert main(["jobs", "--url", url, "--json"]) == 0
    jobs = json.loads(capsys.readouterr().out)
    mine = [j for j in jobs if j["status"] == "succeeded" and j["kind"] == "simulation"]
    assert mine
    assert main(["jobs", mine[0]["id"], "--url", url, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["result"]["St"] > 0


def test_cli_jobs_download_writes_a_jobs_files(url, capsys, tmp_path):
    # A simulation: the job, its figure and its time series (the same bytes as the routes give).
    with Client(url) as c:
        sim = c.wait(c.submit_simulation(_spec(0.09)).id)
        sweep = c.wait(c.submit_sweep(cases=[_spec(a) for a in (0.04, 0.06, 0.08)]).id)
        csv = c.timeseries(sim.id, "csv")
    assert sim.status == sweep.status == "succeeded"
    out = tmp_path / "sim"
    assert main(["jobs", sim.id, "--download", str(out), "--url", url, "--json"]) == 0
    files = {p.rsplit("/", 1)[1] for p in json.loads(capsys.readouterr().out)["files"]}
    assert files == {f"{sim.id}.json", "transient.png", f"{sim.id}.csv", f"{sim.id}.h5"}
    assert json.loads((out / f"{sim.id}.json").read_text())["result"]["St"] == sim.result["St"]
    assert (out / f"{sim.id}.csv").read_bytes() == csv and (out / "transient.png").read_bytes()[:4] == PNG[:4]
    assert (out / f"{sim.id}.h5").read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"
    # A sweep: the job, its figures, and results.json and cases.csv as `flexswim sweep --out` writes them.
    out = tmp_path / "sweep"
    assert main(["jobs", sweep.id, "--download", str(out), "--url", url]) == 0
    listed = capsys.readouterr().out.split()
    assert {f"{sweep.id}.json", "results.json", "cases.csv", "st_vs_astar.png"} <= {
        p.rsplit("/", 1)[1] for p in listed
    }
    assert json.loads((out / "results.json").read_text())["fit"]["p"]["n"] == 3
    # Bad use: no ID, or with --cancel.
    assert main(["jobs", "--download", str(out), "--url", url]) == 2
    assert main(["jobs", sweep.id, "--cancel", "--download", str(out), "--url", url]) == 2
    assert "--download DIR needs a job ID" in capsys.readouterr().err


def test_cli_errors(url, capsys):
    assert main(["submit", "--panels", "2", "--url", url]) == 2  # rejected here, before the service
    assert main(["submit", "--sweep", "nope", "--url", url]) == 2
    assert main(["jobs", "nope", "--url", url]) == 2  # 404 from the service
    err = capsys.readouterr().err
    assert err.count("\n") == 3 and "404" in err.splitlines()[-1]
    assert main(["jobs", "--url", f"http://127.0.0.1:{_free_port()}"]) == 1
    assert "cannot reach the service" in capsys.readouterr().err
    assert main(["serve", "--db", "/proc/no-such-dir/jobs.sqlite3", "--port", str(_free_port())]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot open the job store" in err


def test_api_keys_are_required_and_each_key_sees_only_its_jobs(tmp_path):
    port = _free_port()
    proc = _start(tmp_path / "jobs.sqlite3", port, env={"FLEXSWIM_API_KEYS": "k1,k2"})
    base = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
            for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": "k1"}):
                for method, path in (
                    ("GET", "/v1/jobs"),
                    ("GET", "/v1/jobs/nope/events"),
                    ("POST", "/v1/jobs"),
                ):
                    r = http.request(method, path, headers=headers, json={"kind": "simulation"})
                    assert r.status_code == 401 and r.headers["content-type"].startswith(PROBLEM)
                    assert r.headers["www-authenticate"] == "Bearer"
            assert http.get("/healthz").status_code == 200  # the health check stays open
        with Client(base) as anon, pytest.raises(ServiceError) as err:
            anon.list()
        assert err.value.status == 401
        with Client(base, api_key="k1") as one, Client(base, api_key="k2") as two:
            job = one.submit_simulation(_spec(0.09))
            # The other key can neither see, list, cancel, delete nor wait for it ...
            for call in (two.get, two.cancel, two.delete):
                with pytest.raises(ServiceError) as err:
                    call(job.id)
                assert err.value.status == 404
            assert job.id not in [j.id for j in two.list(limit=500)]
            # ... and the same body under the other key is that key's own job, not a shared one.
            theirs = two.submit_simulation(_spec(0.09))
            assert theirs.id != job.id and theirs.deduplicated is False
            assert one.wait(job.id, timeout=30).status == "succeeded"
            assert two.wait(theirs.id, timeout=30).status == "succeeded"
            assert [j.id for j in one.list(limit=500)] == [job.id]
        assert main(["jobs", "--url", base, "--api-key", "k1", "--json"]) == 0
    finally:
        _stop(proc)
