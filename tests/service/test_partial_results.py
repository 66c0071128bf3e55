"""What an ended job keeps: the finished cases of a cancelled (or wholly failed) sweep with their fit,
and `converged` of simulations in the listings.

Fast tests use Runners with a stand-in Dask client (tests/service/test_ownership.py) whose futures
are resolved with real results of the linear method (milliseconds); the slow one cancels a sweep on a
real `flexswim serve`.
"""

from __future__ import annotations

import httpx
import pytest
from flexswim.service.store import JobStore
from support.runners import AMPLITUDES, close, flush, linear_sweep, make_runner, new_job, real_result
from support.server import ENDLESS, _wait, serving


def test_cancelling_a_sweep_keeps_the_finished_cases_fitted_with_their_figures(tmp_path):
    runner = make_runner(tmp_path / "jobs.sqlite3")
    try:
        runner.recover()
        job = linear_sweep(runner.store)
        runner.submit(job)
        futures = runner.client.submitted
        for fut in futures[:3]:  # three of the four cases come back, then the sweep is cancelled
            fut.finish(real_result(fut.spec_json))
        flush(runner)
        assert runner.cancel(job["id"])
        flush(runner)  # the figures are drawn after the cancellation
        done = runner.store.get(job["id"])
        assert done["status"] == "cancelled" and done["error"] == "cancelled by request"
        res = done["result"]
        assert [c["case"] for c in res["cases"]] == [0, 1, 2]
        assert [c["A_star"] for c in res["cases"]] == pytest.approx(AMPLITUDES[:3], rel=0.05)
        assert all(c["study"] == "vortex-drag" and c["converged"] for c in res["cases"])
        assert res["partial"] == {"cases_done": 3, "cases_total": 4}
        assert res["fit"]["n_cases"] == 3 and res["fit"]["p"]["n"] == 3  # enough points: fitted
        assert {"st_vs_astar"} <= set(runner.store.figure_names(job["id"]))
        assert futures[3].cancelled() and runner.cancel_events == [job["id"]]
    finally:
        close(runner)


def test_a_sweep_cancelled_with_too_few_cases_keeps_them_unfitted(tmp_path):
    runner = make_runner(tmp_path / "jobs.sqlite3")
    try:
        runner.recover()
        job = linear_sweep(runner.store)
        runner.submit(job)
        first = runner.client.submitted[0]
        first.finish(real_result(first.spec_json))
        flush(runner)
        runner.cancel(job["id"])
        res = runner.store.get(job["id"])["result"]
        assert [c["case"] for c in res["cases"]] == [0] and res["fit"]["n_cases"] == 1
        assert "p" not in res["fit"] or res["fit"]["p"] is None
        assert any(note.startswith("p:") for note in res["fit"]["notes"])  # says why it is not fitted
    finally:
        close(runner)


def test_a_sweep_cancelled_before_any_case_finished_has_no_result(tmp_path):
    runner = make_runner(tmp_path / "jobs.sqlite3")
    try:
        runner.recover()
        job = linear_sweep(runner.store)
        runner.submit(job)
        runner.cancel(job["id"])
        assert runner.store.get(job["id"])["result"] is None
    finally:
        close(runner)


def test_a_sweep_cancelled_through_another_server_gets_the_holders_finished_cases(tmp_path):
    db = tmp_path / "jobs.sqlite3"
    holder, other = make_runner(db), make_runner(db)
    try:
        holder.recover()
        other.recover()
        job = linear_sweep(holder.store)
        holder.submit(job)
        for fut in holder.client.submitted[:3]:
            fut.finish(real_result(fut.spec_json))
        flush(holder)
        assert other.cancel(job["id"])
        assert other.store.get(job["id"])["result"] is None  # the other server has no cases
        holder.heartbeat_once()  # the holder sees the cancellation, stops, and adds what it has
        flush(holder)
        done = other.store.get(job["id"])
        assert done["status"] == "cancelled" and [c["case"] for c in done["result"]["cases"]] == [0, 1, 2]
        assert holder.cancel_events == [job["id"]] and holder.client.submitted[3].cancelled()
        assert other.store.figure_names(job["id"])
    finally:
        close(holder, other)


def test_a_sweep_whose_fit_raises_fails_and_keeps_its_cases(tmp_path):
    runner = make_runner(tmp_path / "jobs.sqlite3")

    def broken_fit(cases):
        raise RuntimeError("injected fit failure")

    runner.fit = broken_fit
    try:
        runner.recover()
        job = linear_sweep(runner.store)
        runner.submit(job)
        for fut in runner.client.submitted:
            fut.finish(real_result(fut.spec_json))
        flush(runner)
        done = runner.store.get(job["id"])
        assert done["status"] == "failed" and "RuntimeError: injected fit failure" in done["error"]
        assert len(done["result"]["cases"]) == 4 and done["result"]["fit"]["n_used"] == 0
    finally:
        close(runner)


def test_listings_show_converged_of_simulations(tmp_path):
    from fastapi.testclient import TestClient
    from flexswim.service.app import create_app
    from flexswim.service.settings import Settings

    store = JobStore(tmp_path / "jobs.sqlite3")
    try:
        ok, unconverged, waiting = (new_job(store, {"body": {"mass": m}}) for m in (10.0, 20.0, 30.0))
        sweep = linear_sweep(store)
        store.finish(ok["id"], "succeeded", result={"converged": True, "St": 0.1})
        store.finish(unconverged["id"], "succeeded", result={"converged": False, "St": 0.2})
        store.finish(sweep["id"], "succeeded", result={"cases": [], "fit": {}})
        app = create_app(Settings(db=tmp_path / "jobs.sqlite3"))
        app.state.store, app.state.runner = store, None  # no lifespan: reads need no runner
        listed = TestClient(app).get("/v1/jobs").json()["items"]
        converged = {j["id"]: j["converged"] for j in listed}
        assert converged == {ok["id"]: True, unconverged["id"]: False, waiting["id"]: None, sweep["id"]: None}
        assert all(j["result"] is None for j in listed)  # still without results
        one = TestClient(app).get(f"/v1/jobs/{unconverged['id']}").json()
        assert one["converged"] is False and one["result"]["converged"] is False
    finally:
        store.close()


@pytest.mark.slow
def test_cancelling_a_sweep_on_a_server_returns_its_finished_cases(tmp_path):
    # Two workers: the case that never ends goes first (the costliest: service/dispatch.py) and holds
    # one; the three linear ones (milliseconds) come back from the other.
    with serving(tmp_path / "jobs.sqlite3", workers=2) as (http, _):
        cases = [{"gait": {"amplitude": a}, "numerics": {"method": "linear"}} for a in AMPLITUDES[:3]]
        cases.append({"gait": {"amplitude": 0.12}, "numerics": ENDLESS})
        job = http.post("/v1/jobs", json={"kind": "sweep", "cases": cases}).json()
        _wait_for_progress(http, job["id"], 0.75)  # the three linear cases are back
        r = http.post(f"/v1/jobs/{job['id']}/cancel")
        assert r.status_code == 200
        done = _wait(http, job["id"])
        assert done["status"] == "cancelled"
        res = done["result"]
        assert [c["case"] for c in res["cases"]] == [0, 1, 2] and res["fit"]["p"]["n"] == 3
        assert res["partial"] == {"cases_done": 3, "cases_total": 4}


def _wait_for_progress(http: httpx.Client, job_id: str, at_least: float, timeout: float = 60.0) -> None:
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        job = http.get(f"/v1/jobs/{job_id}").json()
        assert job["status"] in ("queued", "running"), job
        if job["progress"] >= at_least:
            return
        time.sleep(0.05)
    raise TimeoutError(f"job {job_id} did not get to {at_least}")
