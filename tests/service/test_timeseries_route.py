"""GET /v1/jobs/{id}/timeseries against `flexswim simulate --timeseries`: a live server (one worker,
temporary store) and the command line run the same spec, and give the same series."""

from __future__ import annotations

import io
import json

import h5py
import numpy as np
import pytest
from flexswim.clients.cli import main
from flexswim.fmu.studies import timeseries as ts
from support.server import FAST, PROBLEM, _wait, live_server

pytestmark = pytest.mark.slow

SPEC = {"gait": {"amplitude": 0.1}, "drag": {"cp": 0.01}, "numerics": FAST | {"max_periods": 60}}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with live_server(tmp_path_factory.mktemp("timeseries") / "jobs.sqlite3", timeout=30) as http:
        yield http


def test_the_service_and_the_command_line_give_the_same_series(server, tmp_path):
    job = server.post("/v1/jobs", json={"kind": "simulation", "spec": SPEC}).json()
    done = _wait(server, job["id"])
    assert done["status"] == "succeeded"
    csv = server.get(f"/v1/jobs/{job['id']}/timeseries")
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    (tmp_path / "service.csv").write_bytes(csv.content)
    served, served_spec = ts.read_timeseries(tmp_path / "service.csv")

    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(SPEC))
    assert (
        main(["simulate", "--spec", str(spec_file), "--timeseries", str(tmp_path / "cli.csv"), "--json"]) == 0
    )
    local, local_spec = ts.read_timeseries(tmp_path / "cli.csv")

    assert served_spec == local_spec and list(served) == list(ts.COLUMNS)
    for name in ts.COLUMNS:  # the same code on the same machine: the same numbers
        np.testing.assert_allclose(served[name], local[name], rtol=1e-12, atol=1e-12, err_msg=name)
    assert served["U"][-1] == pytest.approx(done["result"]["U"], rel=0.05)  # a period mean vs the last sample

    h5 = server.get(f"/v1/jobs/{job['id']}/timeseries", params={"format": "hdf5"})
    assert h5.status_code == 200 and h5.headers["content-type"] == "application/x-hdf5"
    with h5py.File(io.BytesIO(h5.content)) as f:
        np.testing.assert_array_equal(f["thrust"][()], served["thrust"])
        assert f["wake"]["x"].shape[0] > 0 and f["U"].attrs["unit"] == "m/s"
    # Stored beside the figures, but not one of them.
    assert server.get(f"/v1/jobs/{job['id']}/figures").json()["names"] == ["transient"]
    assert server.get(f"/v1/jobs/{job['id']}/figures/_timeseries.png").status_code == 404


def test_head_on_the_file_routes_answers_what_get_would(server):
    # `curl -I` on the time-series route was 405: HEAD gives GET's status and headers, no body.
    job = server.post("/v1/jobs", json={"kind": "simulation", "spec": SPEC}).json()
    assert _wait(server, job["id"])["status"] == "succeeded"
    for path in (f"/v1/jobs/{job['id']}/timeseries", f"/v1/jobs/{job['id']}/figures/transient.png"):
        get, head = server.get(path), server.head(path)
        assert head.status_code == get.status_code == 200, path
        assert head.headers["content-type"] == get.headers["content-type"] and head.content == b"", path
    assert server.head(f"/v1/jobs/{job['id']}/figures/nope.png").status_code == 404


def test_a_sweep_has_no_time_series(server):
    job = server.post("/v1/jobs", json={"kind": "sweep", "cases": [SPEC]}).json()
    _wait(server, job["id"])
    r = server.get(f"/v1/jobs/{job['id']}/timeseries")
    assert r.status_code == 404 and r.headers["content-type"] == PROBLEM
    assert "only a simulation job has one" in r.json()["detail"]
    bad = server.get(f"/v1/jobs/{job['id']}/timeseries", params={"format": "xlsx"})
    assert bad.status_code == 422 and bad.json()["errors"][0]["field"] == "format"


def test_a_simulation_submitted_with_animate_has_its_wake_animation(server):
    from PIL import Image

    quick = {"gait": {"amplitude": 0.2}, "numerics": FAST}
    job = server.post("/v1/jobs", json={"kind": "simulation", "spec": quick, "animate": True}).json()
    done = _wait(server, job["id"], timeout=120)
    assert done["status"] == "succeeded"
    r = server.get(f"/v1/jobs/{job['id']}/animation")
    assert r.status_code == 200 and r.headers["content-type"] == "image/gif"
    with Image.open(io.BytesIO(r.content)) as gif:  # 4 frames per beat period over the run
        assert gif.n_frames == 4 * done["result"]["periods"]
    assert server.head(f"/v1/jobs/{job['id']}/animation").status_code == 200
    # The same spec without "animate" is another job (its body is as before), with no animation.
    plain = server.post("/v1/jobs", json={"kind": "simulation", "spec": quick}).json()
    assert plain["id"] != job["id"]
    _wait(server, plain["id"], timeout=120)
    r = server.get(f"/v1/jobs/{plain['id']}/animation")
    assert r.status_code == 404 and r.headers["content-type"] == PROBLEM
    assert 'it was not asked for (submit with "animate": true)' in r.json()["detail"]
    again = server.post("/v1/jobs", json={"kind": "simulation", "spec": quick, "animate": True}).json()
    assert again["id"] == job["id"] and again["deduplicated"] is True
