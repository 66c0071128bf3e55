"""The REST service (FastAPI), prefix /v1. Routes validate and delegate to the store and the runner.

Run it with ``flexswim serve`` (one process: the embedded cluster and the store belong to it) or
``uvicorn --factory service.app:create_app``. Errors are RFC 9457 ``application/problem+json``.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import json
from contextlib import asynccontextmanager
from http import HTTPStatus
from typing import Any

from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response, StreamingResponse
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from fmu import __version__
from fmu.schema import Spec, format_validation_error
from fmu.sweep import PRESETS, preset_cases

from .runner import Runner, job_key
from .settings import Settings
from .store import FINISHED, STATUSES, JobStore

PROBLEM = "application/problem+json"
KINDS = ("simulation", "sweep")
# How long a client should wait before retrying when the queue is full [s].
RETRY_AFTER = 10
# How often the events stream looks at the store [s], and how often it sends a keep-alive comment.
EVENTS_POLL = 0.2
EVENTS_KEEPALIVE = 15.0


class Problem(Exception):
    """An RFC 9457 problem: status, a one-line detail and optional extension members."""

    def __init__(self, status: int, detail: str, headers: dict | None = None, **extra: Any):
        self.status, self.detail, self.headers, self.extra = status, detail, headers or {}, extra


def _problem(status: int, detail: str, headers: dict | None = None, **extra: Any) -> JSONResponse:
    body = {"type": "about:blank", "title": HTTPStatus(status).phrase, "status": status, "detail": detail}
    body.update(extra)
    return JSONResponse(body, status_code=status, media_type=PROBLEM, headers=headers)


# -- job bodies ---------------------------------------------------------------------------------------
def _spec_errors(exc: ValidationError, where: str) -> list[dict]:
    return [
        {"field": ".".join([where, *(str(p) for p in e["loc"])]), "message": e["msg"]} for e in exc.errors()
    ]


def _validate_spec(data: Any, where: str) -> Spec:
    if data is None:
        data = {}
    try:
        return Spec.model_validate(data)
    except ValidationError as exc:
        raise Problem(
            422, f"{where}: {format_validation_error(exc)}", errors=_spec_errors(exc, where)
        ) from exc


def normalise_body(doc: Any) -> dict:
    """The validated job body with every default filled: what the job's key is computed from.

    {"kind": "simulation", "spec": {...}} -> {"kind", "spec"};
    {"kind": "sweep", "preset": NAME, "quick": bool} or {"kind": "sweep", "cases": [spec, ...]}
    -> {"kind", "preset", "cases": [{"study", "spec"}, ...]}. Problem 422 if anything is invalid.
    """
    if not isinstance(doc, dict):
        raise Problem(
            422, "body: expected a JSON object", errors=[{"field": "body", "message": "not an object"}]
        )
    kind = doc.get("kind")
    if kind not in KINDS:
        raise Problem(
            422,
            f"kind: got {kind!r}; allowed {', '.join(KINDS)}",
            errors=[{"field": "kind", "message": f"allowed {', '.join(KINDS)}"}],
        )
    allowed = {"simulation": {"kind", "spec"}, "sweep": {"kind", "preset", "quick", "cases"}}[kind]
    extra = sorted(set(doc) - allowed)
    if extra:
        raise Problem(
            422,
            f"{extra[0]}: not a field of a {kind} job (allowed {', '.join(sorted(allowed))})",
            errors=[{"field": k, "message": "extra field not permitted"} for k in extra],
        )
    if kind == "simulation":
        return {"kind": kind, "spec": _validate_spec(doc.get("spec"), "spec").model_dump(mode="json")}
    preset, cases = doc.get("preset"), doc.get("cases")
    if (preset is None) == (cases is None):
        raise Problem(
            422,
            "preset, cases: give exactly one of them",
            errors=[{"field": "preset", "message": "give preset or cases"}],
        )
    if preset is not None:
        quick = doc.get("quick", False)
        if not isinstance(quick, bool):
            raise Problem(422, f"quick: expected true or false (got {quick!r})")
        if preset not in PRESETS:
            raise Problem(
                422,
                f"preset: got {preset!r}; allowed {', '.join(PRESETS)}",
                errors=[{"field": "preset", "message": f"allowed {', '.join(PRESETS)}"}],
            )
        specs = [(study, s) for study, s in preset_cases(preset, quick=quick)]
    else:
        if "quick" in doc:
            raise Problem(422, "quick: applies to a preset only")
        if not isinstance(cases, list) or not cases:
            raise Problem(422, "cases: expected a non-empty list of specs")
        specs = [(None, _validate_spec(c, f"cases.{i}")) for i, c in enumerate(cases)]
    return {
        "kind": kind,
        "preset": preset,
        "quick": bool(doc.get("quick", False)),
        "cases": [{"study": study, "spec": s.model_dump(mode="json")} for study, s in specs],
    }


def job_document(job: dict, with_result: bool = True) -> dict:
    doc = {k: job[k] for k in ("id", "kind", "status", "progress", "created_at", "started_at", "finished_at")}
    doc["result"] = job["result"] if with_result else None
    doc["error"] = job["error"]
    return doc


async def _read_body(request: Request, limit: int) -> bytes:
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > limit:
        raise Problem(413, f"body of {length} bytes; the limit is {limit}")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise Problem(413, f"body over {limit} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


# -- the app ------------------------------------------------------------------------------------------
def create_app(settings: Settings | None = None) -> FastAPI:
    """The FastAPI app; its lifespan opens the store and starts the runner (and its Dask cluster)."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        store = JobStore(settings.db)
        runner = Runner(store, settings)
        await asyncio.to_thread(runner.start)  # the embedded cluster takes about a second
        app.state.store, app.state.runner = store, runner
        try:
            yield
        finally:
            await asyncio.to_thread(runner.stop)
            store.close()

    app = FastAPI(
        title="flexswim",
        version=__version__,
        description="Self-propelled flexible swimmer: steady-state simulations and sweeps as jobs.",
        lifespan=lifespan,
    )

    @app.exception_handler(Problem)
    async def _on_problem(request: Request, exc: Problem) -> JSONResponse:
        return _problem(exc.status, exc.detail, exc.headers, **exc.extra)

    @app.exception_handler(StarletteHTTPException)
    async def _on_http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _problem(exc.status_code, str(exc.detail), getattr(exc, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def _on_invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [
            {"field": ".".join(str(p) for p in e["loc"] if p not in ("query", "path")), "message": e["msg"]}
            for e in exc.errors()
        ]
        detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors)
        return _problem(422, detail, errors=errors)

    @app.exception_handler(Exception)
    async def _on_error(request: Request, exc: Exception) -> JSONResponse:
        return _problem(500, f"internal error: {type(exc).__name__}")

    def owner(request: Request) -> str:
        """The caller's identity: '' without authentication, else a digest of its API key."""
        if not settings.api_keys:
            return ""
        auth = request.headers.get("authorization", "")
        token = auth.removeprefix("Bearer ").strip() if auth.startswith("Bearer ") else ""
        token = token or request.headers.get("x-api-key", "")
        if not any(hmac.compare_digest(token, k) for k in settings.api_keys):
            raise Problem(401, "missing or unknown API key", headers={"WWW-Authenticate": "Bearer"})
        return hashlib.sha256(token.encode()).hexdigest()[:16]

    def job_or_404(request: Request, job_id: str, who: str) -> dict:
        job = request.app.state.store.get(job_id, who)
        if job is None:
            raise Problem(404, f"no job {job_id!r}")
        return job

    @app.get("/healthz")
    def healthz(request: Request) -> dict:
        return {
            "status": "ok",
            "version": __version__,
            "workers": request.app.state.runner.workers(),
            "active_jobs": request.app.state.store.count_active(),
        }

    @app.get("/v1/presets")
    def presets() -> list[dict]:
        return [
            {"name": p, "cases": len(preset_cases(p)), "quick_cases": len(preset_cases(p, quick=True))}
            for p in PRESETS
        ]

    @app.post(
        "/v1/jobs",
        status_code=202,
        responses={413: {"description": "body too large"}, 422: {}, 503: {"description": "queue full"}},
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {
                    "application/json": {
                        "schema": {
                            "type": "object",
                            "required": ["kind"],
                            "properties": {
                                "kind": {"enum": list(KINDS)},
                                "spec": {"type": "object"},
                                "preset": {"enum": list(PRESETS)},
                                "quick": {"type": "boolean"},
                                "cases": {"type": "array", "items": {"type": "object"}},
                            },
                        }
                    }
                },
            }
        },
    )
    async def submit_job(request: Request, who: str = Depends(owner)) -> JSONResponse:
        raw = await _read_body(request, settings.max_body_bytes)
        try:
            doc = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise Problem(
                422, f"body: not valid JSON ({exc})", errors=[{"field": "body", "message": str(exc)}]
            ) from exc
        body = await run_in_threadpool(normalise_body, doc)
        store, runner = request.app.state.store, request.app.state.runner
        key = job_key(body)
        job = await run_in_threadpool(store.find, key, who)
        created = False
        if job is None:
            if await run_in_threadpool(store.count_active) >= settings.max_queued:
                raise Problem(
                    503,
                    f"{settings.max_queued} jobs queued or running; retry later",
                    headers={"Retry-After": str(RETRY_AFTER)},
                )
            job, created = await run_in_threadpool(store.create, body["kind"], body, key, who)
            if created:
                await run_in_threadpool(runner.submit, job)
        doc = job_document(job) | {"deduplicated": not created}
        return JSONResponse(doc, status_code=202, headers={"Location": f"/v1/jobs/{job['id']}"})

    @app.get("/v1/jobs")
    def list_jobs(
        request: Request,
        status: str | None = Query(None, description=f"one of {', '.join(STATUSES)}"),
        limit: int = Query(50, ge=1, le=500),
        offset: int = Query(0, ge=0),
        who: str = Depends(owner),
    ) -> dict:
        if status is not None and status not in STATUSES:
            raise Problem(422, f"status: got {status!r}; allowed {', '.join(STATUSES)}")
        jobs, total = request.app.state.store.list(status, limit, offset, who)
        return {
            "items": [job_document(j, with_result=False) for j in jobs],
            "total": total,
            "limit": limit,
            "offset": offset,
        }

    @app.get("/v1/jobs/{job_id}")
    def get_job(request: Request, job_id: str, who: str = Depends(owner)) -> dict:
        return job_document(job_or_404(request, job_id, who))

    @app.post("/v1/jobs/{job_id}/cancel")
    def cancel_job(request: Request, job_id: str, who: str = Depends(owner)) -> dict:
        job = job_or_404(request, job_id, who)
        if not request.app.state.runner.cancel(job_id):
            status = request.app.state.store.get(job_id, who)["status"]
            raise Problem(409, f"job {job_id} is {status}: only queued or running jobs can be cancelled")
        return job_document(request.app.state.store.get(job_id, who) or job)

    @app.delete("/v1/jobs/{job_id}", status_code=204)
    def delete_job(request: Request, job_id: str, who: str = Depends(owner)) -> Response:
        job = job_or_404(request, job_id, who)
        if not request.app.state.store.delete(job_id, who):
            raise Problem(409, f"job {job_id} is {job['status']}: cancel it first, or wait until it finishes")
        return Response(status_code=204)

    @app.get(
        "/v1/jobs/{job_id}/events",
        response_class=StreamingResponse,
        responses={200: {"content": {"text/event-stream": {}}, "description": "server-sent events"}},
    )
    async def job_events(request: Request, job_id: str, who: str = Depends(owner)) -> StreamingResponse:
        """Server-sent events: `status` when the status changes, `progress` when the progress does;
        data {"id", "status", "progress"}. The stream ends after a terminal status has been sent."""
        store = request.app.state.store
        job = await run_in_threadpool(job_or_404, request, job_id, who)

        def frame(event: str, job: dict) -> str:
            data = {"id": job["id"], "status": job["status"], "progress": job["progress"]}
            return f"event: {event}\ndata: {json.dumps(data)}\n\n"

        async def stream():
            nonlocal job
            last_status, last_progress = job["status"], job["progress"]
            yield frame("status", job)
            idle = 0.0
            while job["status"] not in FINISHED:
                if await request.is_disconnected():
                    return
                await asyncio.sleep(EVENTS_POLL)
                current = await run_in_threadpool(store.get, job_id, who)
                if current is None:  # deleted meanwhile (only possible once finished)
                    return
                job = current
                if job["progress"] != last_progress and job["status"] not in FINISHED:
                    last_progress = job["progress"]
                    idle = 0.0
                    yield frame("progress", job)
                if job["status"] != last_status:
                    last_status, last_progress = job["status"], job["progress"]
                    idle = 0.0
                    yield frame("status", job)
                else:
                    idle += EVENTS_POLL
                    if idle >= EVENTS_KEEPALIVE:
                        idle = 0.0
                        yield ": keep-alive\n\n"

        return StreamingResponse(
            stream(),
            media_type="text/event-stream",
            headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
        )

    return app
