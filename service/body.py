"""How POST /v1/jobs reads its body: a route class that checks, in this order, the caller (401), the
content type (415), the size (413, before the body is all read), the JSON (422) and the job models
with the service's limits (422, :func:`.models.validate_job`), each with its own problem. FastAPI then
gets the validated job as the route's body parameter (so the OpenAPI request body is the models').
"""

from __future__ import annotations

import json
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.routing import APIRoute
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from .deps import caller
from .models import Job, describe_errors, validate_job
from .problems import Problem
from .settings import Settings


def check_content_type(request: Request) -> None:
    """Problem 415 unless the body is application/json (or application/...+json)."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/json" and not (ctype.startswith("application/") and ctype.endswith("+json")):
        raise Problem(415, f"content-type {ctype or 'missing'!r}: send application/json")


async def read_body(request: Request, limit: int) -> bytes:
    """The body, Problem 413 as soon as it is known to be over ``limit`` bytes."""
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


def decode_json(raw: bytes) -> Any:
    """The JSON document of a body; Problem 422 if it is none."""
    try:
        return json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise Problem(
            422, f"body: not valid JSON ({exc})", errors=[{"field": "body", "message": str(exc)}]
        ) from exc
    except RecursionError as exc:
        raise Problem(
            422, "body: JSON nested too deeply", errors=[{"field": "body", "message": "nested too deeply"}]
        ) from exc


def checked_job(doc: Any, settings: Settings) -> Job:
    """validate_job, its refusal a Problem 422 naming each field."""
    try:
        return validate_job(doc, settings)
    except ValidationError as exc:
        detail, errors = describe_errors(exc)
        raise Problem(422, detail, errors=errors) from None


# A body up to this size is validated on the event loop (a small simulation: about 70 us); a larger
# one (a sweep validates every case: about 35 us per case) in the thread pool, so that it cannot
# hold up the other requests. Measured: the thread hop cost more than a small body's validation
# while the workers keep both cores busy (docs/BENCHMARKS.md, REST service).
INLINE_VALIDATION_BYTES = 1024


class _ReadRequest(Request):
    """A request whose body has been read and validated already: FastAPI gets the job itself."""

    def __init__(self, request: Request, raw: bytes, job: Job):
        super().__init__(request.scope, request.receive)
        self._raw, self._job = raw, job

    async def body(self) -> bytes:
        return self._raw

    async def json(self) -> Any:
        return self._job


class JobBodyRoute(APIRoute):
    """An APIRoute whose JSON body parameter (if it has one) is read and validated as described above;
    FastAPI's own reading would answer 400 to deep JSON, read any size, and know no service limits."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        if self.body_field is None:
            return handler

        async def read_then_handle(request: Request) -> Response:
            settings = request.app.state.settings
            caller(request, settings)  # the caller first, as on every route (FastAPI reads bodies earlier)
            check_content_type(request)
            raw = await read_body(request, settings.max_body_bytes)
            data = decode_json(raw)
            if len(raw) <= INLINE_VALIDATION_BYTES:
                job = checked_job(data, settings)
            else:
                job = await run_in_threadpool(checked_job, data, settings)
            return await handler(_ReadRequest(request, raw, job))

        return read_then_handle
