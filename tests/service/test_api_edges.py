"""The REST API at its edges, in process (milliseconds): no input answers 5xx, every refusal names
what the client wrote.

The app runs over Starlette's TestClient without its lifespan: a real job store in a temporary
folder, and a stub runner in place of the Dask one (it records what it is given), so that what is
checked is the HTTP face (routes, parameters, bodies, problems) and not the cluster. The live
service tests (test_service.py) run the same routes over a real server.

Checked here: integer query parameters out of their range (one past SQLite's 64-bit integers
included) are 422 naming the parameter and both bounds; an empty ``status`` is no filter; a 405's
Allow header lists exactly the methods the path answers; every 422 has ``detail`` and ``errors``
whose fields are the paths the client wrote, spelt as in the detail, with no Python words; a sweep
given as {"base", "grid"} (the CLI's sweep-file form) is expanded as the CLI expands it, with
max_cases checked before the expansion.
"""

from __future__ import annotations

import itertools
import json
import time

import pytest
from fastapi.testclient import TestClient
from flexswim.fmu.studies.presets import load_sweep_file
from flexswim.service.app import create_app
from flexswim.service.documents import MAX_OFFSET
from flexswim.service.intake import Intake
from flexswim.service.models import normalise_body
from flexswim.service.settings import Settings
from flexswim.service.store import JobStore

PROBLEM = "application/problem+json"
# Words that are Python's or pydantic's, not the client's: none may reach a problem document.
LEAKS = ("got None", "Value error", "instance of", "pick()", "Dictionary", "WaveGait", "Traceback")


class StubRunner:
    """The Runner's face the routes use, running nothing."""

    def __init__(self) -> None:
        self.submitted: list[dict] = []

    def submit(self, job: dict) -> None:
        self.submitted.append(job)

    def submit_many(self, jobs: list[dict]) -> None:
        self.submitted.extend(jobs)

    def cancel(self, job_id: str) -> bool:
        return False

    def workers(self) -> int:
        return 0

    def dask_status(self) -> str:
        return "stub"


@pytest.fixture
def app(tmp_path):
    app = create_app(Settings(db=tmp_path / "jobs.sqlite3", max_cases=6, max_panels=50))
    app.state.store, app.state.runner = JobStore(tmp_path / "jobs.sqlite3"), StubRunner()
    app.state.intake = Intake(app.state.store, app.state.runner, None)
    app.state.intake.start()
    yield app
    app.state.intake.stop()
    app.state.store.close()


@pytest.fixture
def http(app):
    # No `with`: the lifespan (store and Dask cluster) is the fixture's; a server error is an answer.
    return TestClient(app, raise_server_exceptions=False)


def _refused(r, status: int = 422) -> dict:
    """The problem document of a refusal, checked for what every one of them must have."""
    assert r.status_code == status, (r.status_code, r.text[:300])
    assert r.headers["content-type"].startswith(PROBLEM)
    doc = r.json()
    assert doc["status"] == status and doc["detail"]
    assert not any(leak in r.text for leak in LEAKS), r.text
    if status == 422:
        assert doc["errors"], doc
        for e in doc["errors"]:
            assert f"{e['field']}:" in doc["detail"], (e["field"], doc["detail"])  # spelt alike
    return doc


@pytest.mark.parametrize(
    ("name", "value", "allowed"),
    [
        ("offset", str(2**63), f"allowed 0 <= offset <= {MAX_OFFSET}"),  # was a 500 (OverflowError)
        ("offset", str(MAX_OFFSET + 1), f"allowed 0 <= offset <= {MAX_OFFSET}"),
        ("offset", "1" + "0" * 40, f"allowed 0 <= offset <= {MAX_OFFSET}"),
        ("offset", "-1", f"allowed 0 <= offset <= {MAX_OFFSET}"),
        ("limit", "0", "allowed 1 <= limit <= 500"),
        ("limit", "501", "allowed 1 <= limit <= 500"),
        ("limit", "abc", "allowed 1 <= limit <= 500"),
        ("limit", "1.5", "allowed 1 <= limit <= 500"),
    ],
)
def test_integer_query_parameters_out_of_range_are_422_naming_both_bounds(http, name, value, allowed):
    doc = _refused(http.get("/v1/jobs", params={name: value}))
    assert doc["detail"].startswith(f"{name}: ") and allowed in doc["detail"], doc["detail"]
    assert [e["field"] for e in doc["errors"]] == [name]


def test_the_largest_offset_is_an_empty_page(http):
    r = http.get("/v1/jobs", params={"offset": MAX_OFFSET, "limit": 500})
    assert r.status_code == 200 and r.json() == {"items": [], "total": 0, "limit": 500, "offset": MAX_OFFSET}


def test_an_empty_status_is_no_filter_and_an_unknown_one_is_422(http, app):
    store = app.state.store
    for mass in (50.0, 60.0):
        body = normalise_body({"kind": "simulation", "spec": {"body": {"mass": mass}}}, app.state.settings)
        job, _ = store.create("simulation", body, f"key-{mass}")
    store.mark_progress(job["id"], 0.0)
    assert http.get("/v1/jobs", params={"status": ""}).json()["total"] == 2
    running = http.get("/v1/jobs", params={"status": "running"}).json()
    assert [j["id"] for j in running["items"]] == [job["id"]]
    doc = _refused(http.get("/v1/jobs", params={"status": "bogus"}))
    assert doc["errors"][0]["field"] == "status" and "'queued'" in doc["detail"]


@pytest.mark.parametrize(
    ("path", "method", "allow"),
    [
        ("/v1/jobs", "DELETE", ["GET", "POST"]),  # two routes on one path
        ("/v1/jobs/nope", "PUT", ["GET", "DELETE"]),
        ("/v1/jobs/nope/cancel", "GET", ["POST"]),
        ("/v1/jobs/nope/figures/transient.png", "POST", ["GET", "HEAD"]),  # HEAD: curl -I
        ("/healthz", "PATCH", ["GET"]),
        ("/docs-static/swagger-ui.css", "POST", ["GET", "HEAD"]),  # a mounted folder
    ],
)
def test_405_allow_lists_every_method_the_path_answers(http, path, method, allow):
    r = http.request(method, path)
    _refused(r, 405)
    assert r.headers["allow"] == ", ".join(allow)
    # Exactly those: every listed method is routed (whatever it then answers), every other is 405.
    for m in ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE"):
        status = http.request(m, path).status_code
        assert (status != 405) == (m in allow), (m, path, status)


# (body, the fields its errors must name, in order)
BAD_BODIES = [
    ({}, ["kind"]),
    ({"spec": {}}, ["kind"]),
    ({"kind": None}, ["kind"]),
    ({"kind": 7}, ["kind"]),
    ([1, 2], ["body"]),
    ({"kind": "simulation", "spec": [1]}, ["spec"]),
    ({"kind": "simulation", "spec": {"gait": 5}}, ["spec.gait"]),
    ({"kind": "simulation", "spec": {"gait": {"type": 5}}}, ["spec.gait.type"]),
    ({"kind": "simulation", "spec": {"gait": {"type": "nope"}}}, ["spec.gait.type"]),
    ({"kind": "simulation", "spec": {"gait": {"amplitude": "0.1"}}}, ["spec.gait.amplitude"]),
    ({"kind": "simulation", "spec": {"gait": {"wave": 1}}}, ["spec.gait.wave"]),  # a key named wave
    (
        {
            "kind": "simulation",
            "spec": {"gait": {"type": "heave_pitch", "heave": -1}, "body": {"mass": True}},
        },
        ["spec.gait.heave", "spec.body.mass"],
    ),
    ({"kind": "simulation", "spec": {"gait": {"amplitude": 0.9}}}, ["spec"]),  # a whole-spec check
    ({"kind": "simulation", "spec": {"numerics": {"panels": 2**70}}}, ["spec.numerics.panels"]),
    ({"kind": "simulation", "spec": {"numerics": {"panels": 51}}}, ["spec.numerics.panels"]),
    ({"kind": "simulation", "spec": {"numerics": {"panels": 1.5}}}, ["spec.numerics.panels"]),
    ({"kind": "simulation", "extra": 1}, ["extra"]),
    ({"kind": "sweep"}, ["body"]),
    ({"kind": "sweep", "preset": "paper", "cases": [{}]}, ["cases"]),
    ({"kind": "sweep", "preset": 5}, ["preset"]),
    ({"kind": "sweep", "preset": "paper", "quick": 1}, ["quick"]),
    ({"kind": "sweep", "cases": {"a": 1}}, ["cases"]),
    ({"kind": "sweep", "cases": [{}, 5, {"gait": {"amplitude": -1}}]}, ["cases.1", "cases.2.gait.amplitude"]),
    ({"kind": "sweep", "cases": [{}] * 7}, ["cases"]),  # over max_cases
]


@pytest.mark.parametrize(("body", "fields"), BAD_BODIES, ids=[str(b)[:60] for b, _ in BAD_BODIES])
def test_every_422_names_the_fields_as_the_client_wrote_them(http, app, body, fields):
    doc = _refused(http.post("/v1/jobs", json=body))
    assert [e["field"] for e in doc["errors"]] == fields, doc
    assert not app.state.runner.submitted


def test_a_grid_sweep_runs_the_cases_the_cli_makes_of_the_same_file(http, app, tmp_path):
    grid = {"gait.amplitude": [0.1, 0.2], "drag.cp": [0.0, 0.01, 0.1]}
    base = {"body": {"length": 2.0}, "numerics": {"panels": 10}}
    r = http.post("/v1/jobs", json={"kind": "sweep", "base": base, "grid": grid})
    assert r.status_code == 202, r.text
    (job,) = app.state.runner.submitted
    # The CLI's reading of the same sweep file (flexswim sweep FILE.json), case for case, in order.
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps({"base": base, "grid": grid}))
    cli = [spec.model_dump(mode="json") for _, spec in load_sweep_file(path)]
    assert [c["spec"] for c in job["body"]["cases"]] == cli
    assert [(c["gait"]["amplitude"], c["drag"]["cp"]) for c in cli] == list(itertools.product(*grid.values()))
    assert all(c["body"]["length"] == 2.0 and c["numerics"]["panels"] == 10 for c in cli)
    # The same cases listed are the same job: no second run.
    again = http.post("/v1/jobs", json={"kind": "sweep", "cases": cli})
    assert again.json()["id"] == r.json()["id"] and again.json()["deduplicated"] is True
    assert len(app.state.runner.submitted) == 1


BAD_GRIDS = [
    ({"grid": {"gait.amplitude": [0.1, -1]}}, ["grid.gait.amplitude.1"]),
    ({"base": {"gait": {"amplitude": -3}}, "grid": {"drag.cp": [0.1]}}, ["base.gait.amplitude"]),
    ({"grid": {"gait.amplitude": [0.1, 0.9]}}, ["grid"]),  # A* > 0.5: the detail names the combination
    ({"grid": {"numerics.panels": [10, 60]}}, ["grid.numerics.panels.1"]),  # over max_panels
    ({"base": {"numerics": {"panels": 60}}, "grid": {"drag.cp": [0.1]}}, ["base.numerics.panels"]),
    ({"grid": {"gait.nope": [0.1]}}, ["grid.gait.nope.0"]),
    ({"grid": {"gait.amplitude": [True]}}, ["grid.gait.amplitude.0"]),
    ({"grid": {"gait.amplitude": []}}, ["grid.gait.amplitude"]),
    ({"grid": {"gait.amplitude": 0.1}}, ["grid.gait.amplitude"]),
    ({"grid": {"gait amplitude": [0.1]}}, ["grid.gait amplitude"]),
    ({"grid": {"gait": [{}], "gait.amplitude": [0.1]}}, ["grid.gait.amplitude"]),
    ({"base": {"gait": None}, "grid": {"gait.amplitude": [0.1]}}, ["base.gait"]),
    ({"base": 5, "grid": {"gait.amplitude": [0.1]}}, ["base"]),
    ({"grid": {}}, ["grid"]),
    ({"grid": [1]}, ["grid"]),
    ({"grid": {"drag.cp": [0.0, 0.01, 0.1, 0.2], "drag.alpha": [0.0, 1.0]}}, ["grid"]),  # 8 > max_cases
    ({"grid": {"drag.cp": [0.1]}, "cases": [{}]}, ["grid"]),  # named after the second form given
    ({"grid": {"drag.cp": [0.1]}, "extra": 1}, ["extra"]),
]


@pytest.mark.parametrize(("body", "fields"), BAD_GRIDS, ids=[str(b)[:60] for b, _ in BAD_GRIDS])
def test_a_refused_grid_names_the_grid_key_or_base_field(http, app, body, fields):
    doc = _refused(http.post("/v1/jobs", json={"kind": "sweep", **body}))
    assert [e["field"] for e in doc["errors"]] == fields, doc
    assert not app.state.runner.submitted


def test_a_grid_over_max_cases_is_refused_before_it_is_expanded(http):
    grid = {"gait.amplitude": [0.1] * 1000, "drag.cp": [0.0] * 1000, "drag.alpha": [0.0] * 1000}
    t0 = time.perf_counter()
    doc = _refused(http.post("/v1/jobs", json={"kind": "sweep", "grid": grid}))
    assert time.perf_counter() - t0 < 2.0  # 10^9 combinations were counted, not made
    assert doc["detail"] == "grid: 1000000000 combinations; this service accepts 1 to 6 (FLEXSWIM_MAX_CASES)"
    detail = _refused(http.post("/v1/jobs", json={"kind": "sweep", "grid": {"gait.amplitude": [0.1, 0.9]}}))
    assert "in the combination gait.amplitude=0.9" in detail["detail"]


def test_the_openapi_document_describes_the_grid_form_and_the_bounds(http):
    doc = http.get("/openapi.json").json()
    grid = doc["components"]["schemas"]["GridSweepJob"]
    assert grid["required"] == ["kind", "grid"] and grid["additionalProperties"] is False
    assert grid["properties"]["grid"]["minProperties"] == 1
    params = {p["name"]: p["schema"] for p in doc["paths"]["/v1/jobs"]["get"]["parameters"]}
    assert params["offset"]["maximum"] == MAX_OFFSET and params["limit"]["maximum"] == 500
    assert "" in params["status"]["anyOf"][0]["enum"]


def test_a_huge_job_id_is_a_short_404_or_405(http):
    # The id is echoed in the detail: cut, so a 60 kB path does not come back as a 60 kB problem.
    long = "x" * 60_000
    for path in (f"/v1/jobs/{long}", f"/v1/jobs/{long}/cancel", f"/v1/jobs/{long}/figures/transient.png"):
        r = http.post(path) if path.endswith("cancel") else http.get(path)
        doc = _refused(r, 404)
        assert len(doc["detail"]) < 200, (path[:40], len(doc["detail"]))
    doc = _refused(http.put(f"/v1/jobs/{long}"), 405)
    assert len(doc["detail"]) < 200 and doc["detail"].endswith("allowed GET, DELETE")
