"""RFC 9457 problem details (``application/problem+json``): every error the service answers.

:class:`Problem` is what routes raise; :data:`HANDLERS` turn it, HTTP errors, FastAPI's request
validation errors, job-store errors (503 with Retry-After) and anything unexpected (500) into
problem documents; the ``*_response`` values document them in OpenAPI, where :func:`openapi` adds
the Problem schema (from :class:`ProblemDocument`) that they reference.
"""

from __future__ import annotations

import logging
import sqlite3
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from flexswim.fmu.model.schema import allowed_range
from pydantic import BaseModel, Field, TypeAdapter
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

log = logging.getLogger("flexswim.service")

PROBLEM = "application/problem+json"
# How long a client should wait before retrying when the queue is full or the store cannot write [s].
RETRY_AFTER = 10
REF = "#/components/schemas/{model}"


class Problem(Exception):
    """An RFC 9457 problem: HTTP status, a one-line detail, extra headers and extension members
    (``errors``: one {"field", "message"} per offending field)."""

    def __init__(self, status: int, detail: str, headers: dict | None = None, **extra: Any):
        super().__init__(status, detail)
        self.status, self.detail, self.headers, self.extra = status, detail, headers or {}, extra


class FieldError(BaseModel):
    field: str = Field(description="dotted path of the offending field (spec.numerics.panels)")
    message: str


class ProblemDocument(BaseModel):
    """The body of every error answer."""

    type: str = Field(description="always about:blank: the status says what kind of problem it is")
    title: str = Field(description="the status's reason phrase")
    status: int
    detail: str = Field(description="one line: the field, the value and the allowed range or limit")
    errors: list[FieldError] | None = Field(None, description="invalid input: one entry per field")


def problem_response(status: int, detail: str, headers: dict | None = None, **extra: Any) -> JSONResponse:
    """A problem+json answer."""
    body = {"type": "about:blank", "title": HTTPStatus(status).phrase, "status": status, "detail": detail}
    body.update(extra)
    return JSONResponse(body, status_code=status, media_type=PROBLEM, headers=headers)


# -- handlers -------------------------------------------------------------------------------------------
async def _on_problem(request: Request, exc: Problem) -> JSONResponse:
    return problem_response(exc.status, exc.detail, exc.headers, **exc.extra)


# The methods a 405's Allow header may name (RFC 9110 section 9).
METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def allowed_methods(request: Request) -> list[str]:
    """Every method some route of the app answers at the request's path. Starlette's own 405 names
    only the first route whose path matched (GET /v1/jobs and POST /v1/jobs are two routes), so each
    method is tried against every route through the public ``matches`` (FastAPI nests included
    routers: their routes are not in ``app.routes``)."""
    routes = request.app.router.routes
    return [
        method
        for method in METHODS
        if any(route.matches({**request.scope, "method": method})[0] is Match.FULL for route in routes)
    ]


async def _on_http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    headers = dict(getattr(exc, "headers", None) or {})
    if exc.status_code == 405:
        # A mounted app (the docs' static files) is no route with methods: its own Allow stays.
        methods = allowed_methods(request)
        if methods:
            headers["Allow"] = ", ".join(methods)
        path = request.url.path if len(request.url.path) <= 80 else request.url.path[:77] + "..."
        detail = f"{request.method[:20]} {path}: allowed {headers.get('Allow', 'none')}"
        return problem_response(405, detail, headers)
    return problem_response(exc.status_code, str(exc.detail), headers or None)


def shown(value: Any) -> str:
    """A short rendering of a value a client sent, in JSON's words for null and booleans (a client
    never wrote None); an int of 5000 digits has no repr, and 1 MB of text is cut."""
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    if isinstance(value, int) and value.bit_length() > 64:
        return f"an integer of {value.bit_length()} bits"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def json_type(value: Any) -> str:
    """The JSON name of a decoded value's type (array, not list)."""
    names = {dict: "object", list: "array", str: "string", bool: "boolean", int: "number", float: "number"}
    return "null" if value is None else names.get(type(value), type(value).__name__)


def clean_message(msg: str) -> str:
    """pydantic's message without its 'Value error, ' prefix (a Python exception's name)."""
    return msg.removeprefix("Value error, ").removeprefix("Assertion failed, ")


def _param_range(request: Request, name: str) -> str | None:
    """'lo <= name <= hi' of the route's parameter ``name`` from its ge/gt/le/lt bounds, if any."""
    dependants = [getattr(request.scope.get("route"), "dependant", None)]
    params = []
    while dependants:  # the route's own parameters and its dependencies'
        d = dependants.pop()
        if d is not None:
            params += [*d.query_params, *d.path_params, *d.header_params, *d.cookie_params]
            dependants += d.dependencies
    for param in params:
        if param.alias != name:
            continue
        rng = allowed_range(param.field_info, name, number=str)  # str: 2^53 - 1 stays exact
        if rng:
            return rng
    return None


async def _on_invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
    """Query, path and header parameters (a job body is validated by the route itself: see
    service.body): 'name: what is wrong (got value; allowed range)' per parameter, the range from the
    route's own bounds, so a 422 says both ends whichever one was crossed."""
    errors, parts = [], []
    for e in exc.errors():
        loc = [str(p) for p in e["loc"]]
        field = ".".join(loc[1:] if loc and loc[0] in ("query", "path", "header", "cookie", "body") else loc)
        field = field or "request"
        message = clean_message(e["msg"])
        extra = []
        if e["type"] != "missing" and "input" in e:
            extra.append(f"got {shown(e['input'])}")
        rng = _param_range(request, field)
        if rng:
            extra.append(f"allowed {rng}")
        parts.append(f"{field}: {message}" + (f" ({'; '.join(extra)})" if extra else ""))
        errors.append({"field": field, "message": message})
    return problem_response(422, "; ".join(parts), errors=errors)


async def _on_store_error(request: Request, exc: sqlite3.Error) -> JSONResponse:
    # A full or read-only disk, a locked file: nothing new is accepted, nothing accepted is lost.
    log.error("job store: %s", exc)
    return problem_response(
        503, f"the job store cannot be used ({exc}); retry later", {"Retry-After": str(RETRY_AFTER)}
    )


async def _on_error(request: Request, exc: Exception) -> JSONResponse:
    return problem_response(500, f"internal error: {type(exc).__name__}")


HANDLERS = {
    Problem: _on_problem,
    StarletteHTTPException: _on_http,
    RequestValidationError: _on_invalid,
    sqlite3.Error: _on_store_error,
    Exception: _on_error,
}


# -- OpenAPI --------------------------------------------------------------------------------------------
def problem_doc(description: str) -> dict[str, Any]:
    """An OpenAPI response whose body is a Problem."""
    return {
        "description": description,
        "content": {PROBLEM: {"schema": {"$ref": REF.format(model="Problem")}}},
    }


# Responses of a route, as FastAPI's ``responses`` takes them (status -> OpenAPI response object).
Responses = dict[int | str, dict[str, Any]]
UNAUTHORIZED: Responses = {401: problem_doc("missing or unknown API key (only when API keys are configured)")}
NOT_FOUND: Responses = {404: problem_doc("no such job (or not the caller's)")}
INVALID: Responses = {422: problem_doc("invalid input; `errors` names each field")}
UNAVAILABLE: Responses = {
    503: problem_doc("the job store cannot be written (full or read-only disk); see Retry-After")
}


def openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's document of ``app`` (generated from the routes and their models), with the Problem
    schema its error responses reference; made once."""
    if app.openapi_schema is None:
        doc = FastAPI.openapi(app)  # sets app.openapi_schema
        schema = TypeAdapter(ProblemDocument).json_schema(ref_template=REF)
        components = doc.setdefault("components", {}).setdefault("schemas", {})
        components.update(schema.pop("$defs", {}))
        components["Problem"] = schema
        return doc
    return app.openapi_schema
