"""The service's OpenAPI document: generated from the models, and kept by the running service.

The first test reads /openapi.json of an app in process (no store, no cluster: the document needs
neither) and checks that the request body of POST /v1/jobs and the job documents of its 202 and of
GET /v1/jobs/{id} are the models of flexswim.service.models, whose results are the result models of
flexswim.fmu (CaseResult, SweepResult), and that every reference resolves.

The second runs schemathesis over the document, against a real `flexswim serve`, as its command
line (`schemathesis run`, all phases: examples, coverage and fuzzing at 100 cases per operation,
then stateful sequences over the links it infers at 20, with a fixed seed). Every operation gets
requests valid and invalid by the schema;
the job body's schema is the Spec schema. The checks: no 5xx; every status code, content type, header
and body as documented; data the schema calls invalid is refused with a 4xx. Not checked: that every
schema-valid body is accepted (positive data acceptance), since the service refuses on purpose what a
JSON schema cannot say (A* and the spine slope relative to the length; numerics over the service's
limits; see flexswim.service.models).

The server's queue is large enough that the fuzzer never meets the (documented, separately tested)
503, which the no-5xx check would count, and its case time limit is short, so that what it submits
cannot keep the one worker busy (sweeps of at most 10 cases).
"""

from __future__ import annotations

import asyncio
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from flexswim.service.app import create_app
from flexswim.service.settings import Settings
from support.server import _free_port, _start, _stop, _wait_healthy

REF = "#/components/schemas/"

CHECKS = (
    "not_a_server_error",
    "status_code_conformance",
    "content_type_conformance",
    "response_headers_conformance",
    "response_schema_conformance",
    "negative_data_rejection",
)


def _document(tmp_path) -> dict:
    """GET /openapi.json of an app in process (httpx's ASGI transport runs no lifespan: none needed)."""
    app = create_app(Settings(db=tmp_path / "unused.sqlite3"))

    async def get() -> httpx.Response:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://flexswim") as http:
            return await http.get("/openapi.json")

    r = asyncio.run(get())
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    return r.json()


def _refs(schema: dict) -> set[str]:
    """The component names a schema's anyOf/oneOf (or the schema itself) refers to."""
    options = schema.get("oneOf") or schema.get("anyOf") or [schema]
    return {o["$ref"].removeprefix(REF) for o in options if "$ref" in o}


def _all_refs(node) -> set[str]:
    if isinstance(node, dict):
        own = {node["$ref"]} if isinstance(node.get("$ref"), str) else set()
        return own.union(*(_all_refs(v) for v in node.values()))
    if isinstance(node, list):
        return set().union(*(_all_refs(v) for v in node))
    return set()


def test_job_bodies_and_job_documents_are_the_models(tmp_path):
    doc = _document(tmp_path)
    schemas = doc["components"]["schemas"]
    post = doc["paths"]["/v1/jobs"]["post"]
    body = post["requestBody"]
    assert body["required"] is True and list(body["content"]) == ["application/json"]
    assert _refs(body["content"]["application/json"]["schema"]) == {
        "SimulationJob",
        "PresetSweepJob",
        "CasesSweepJob",
        "GridSweepJob",
    }
    assert schemas["SimulationJob"]["properties"]["spec"]["$ref"] == REF + "Spec"
    assert schemas["CasesSweepJob"]["properties"]["cases"]["items"]["$ref"] == REF + "Spec"
    assert schemas["PresetSweepJob"]["properties"]["preset"]["enum"] == [
        "vortex-drag",
        "pressure-drag",
        "skin-friction",
        "paper",
    ]
    for job in ("SimulationJob", "PresetSweepJob", "CasesSweepJob", "GridSweepJob"):
        assert "kind" in schemas[job]["required"] and schemas[job]["additionalProperties"] is False
    answers = {
        ("/v1/jobs", "post", "202"),
        ("/v1/jobs/{job_id}", "get", "200"),
        ("/v1/jobs/{job_id}/cancel", "post", "200"),
    }
    for path, method, status in answers:
        content = doc["paths"][path][method]["responses"][status]["content"]
        assert content["application/json"]["schema"] == {"$ref": REF + "JobDocument"}, (path, method)
    listing = doc["paths"]["/v1/jobs"]["get"]["responses"]["200"]["content"]["application/json"]
    assert listing["schema"] == {"$ref": REF + "JobList"}
    assert schemas["JobList"]["properties"]["items"]["items"]["$ref"] == REF + "JobDocument"
    job = schemas["JobDocument"]
    assert _refs(job["properties"]["result"]) == {"CaseResult", "SweepResult"}
    assert {"id", "kind", "status", "progress", "result", "error"} <= set(job["required"])
    assert schemas["SweepResult"]["properties"]["cases"]["items"]["$ref"] == REF + "CaseResult"
    assert {"St", "Re", "Sw", "A_star", "U", "thrust", "drag"} <= set(schemas["CaseResult"]["properties"])
    # Errors are problem documents, and every reference in the document resolves.
    assert post["responses"]["422"]["content"]["application/problem+json"]["schema"] == {
        "$ref": REF + "Problem"
    }
    assert {"type", "title", "status", "detail"} <= set(schemas["Problem"]["required"])
    missing = {r for r in _all_refs(doc) if r.removeprefix(REF) not in schemas}
    assert not missing, missing


@pytest.mark.slow
def test_api_conforms_to_its_openapi_document(tmp_path):
    port = _free_port()
    env = {"FLEXSWIM_MAX_QUEUED": "100000", "FLEXSWIM_CASE_TIME_LIMIT": "1", "FLEXSWIM_MAX_CASES": "10"}
    proc = _start(tmp_path / "jobs.sqlite3", port, env=env)
    base = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            _wait_healthy(http, proc)
        # Every phase: examples, coverage and fuzzing with 100 cases per operation; the stateful
        # sequences with 20 (100 take 5.5 min of the suite's time on 2 cores: they were run once
        # by hand with 100: docs/RELIABILITY.md, section 3).
        # (the stateful phase reaches the 10 operations that have links; all 12 in the others)
        for phases, examples, tested in (("examples,coverage,fuzzing", "100", 12), ("stateful", "20", 10)):
            cmd = [
                str(Path(sys.executable).with_name("schemathesis")),
                "run",
                f"{base}/openapi.json",
                "--phases",
                phases,
                "--checks",
                ",".join(CHECKS),
                "--max-examples",
                examples,
                "--seed",
                "20261212",
                "--report-dir",
                str(tmp_path / "schemathesis"),
            ]
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
            report = run.stdout[-6000:] + run.stderr[-2000:]
            assert run.returncode == 0, report
            summary = report.split("SUMMARY")[-1]
            assert f"Tested: {tested}" in summary and "generated" in summary and " passed" in summary, report
        with httpx.Client(base_url=base, timeout=10) as http:
            assert http.get("/healthz").status_code == 200  # and the service is still healthy
    finally:
        _stop(proc)
