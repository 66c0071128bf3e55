"""The jobs: submit (POST /v1/jobs), list, get, cancel and delete. Routes validate and delegate to the
job store and the runner; the body of a submission is read and validated by :class:`.body.JobBodyRoute`.
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Body, Query, Response
from fastapi.responses import JSONResponse

from ..body import JobBodyRoute
from ..deps import IntakeDep, JobDep, OwnerDep, RunnerDep, StoreDep
from ..documents import MAX_LIMIT, MAX_OFFSET, JobDocument, JobList, job_document
from ..models import JobBody
from ..problems import INVALID, NOT_FOUND, UNAUTHORIZED, UNAVAILABLE, Problem, problem_doc, shown
from ..rows import STATUSES

router = APIRouter(prefix="/v1/jobs", route_class=JobBodyRoute)


@router.post(
    "",
    status_code=202,
    response_model=JobDocument,
    responses={
        **UNAUTHORIZED,
        413: problem_doc("body over max_body_bytes"),
        415: problem_doc("the body is not application/json"),
        422: problem_doc(
            "invalid body, or numerics or cases over this service's limits (settings max_panels, "
            "max_steps_per_period, max_periods, max_cases); `errors` names each field"
        ),
        503: problem_doc(
            "queue full (max_queued), the service stopping, or the store cannot write; see Retry-After"
        ),
    },
)
async def submit_job(
    job: Annotated[JobBody, Body(description="a simulation, a preset sweep or a sweep of cases")],
    who: OwnerDep,
    intake: IntakeDep,
) -> JSONResponse:
    """Accept a job (202, `Location: /v1/jobs/{id}`). The same body, with defaults spelt out or not,
    answers the job it named before (`deduplicated`: true) unless that one failed or was cancelled.
    The job is stored (with the submissions that arrived meanwhile, in one transaction: see
    :mod:`..intake`) and handed to the runner before the answer; a read-only store answers the jobs
    it holds, any other submission gets the store's own 503."""
    found, created = await intake.submit(job, who)
    doc = job_document(found) | {"deduplicated": not created}
    return JSONResponse(doc, status_code=202, headers={"Location": f"/v1/jobs/{found['id']}"})


@router.get("", response_model=JobList, responses={**UNAUTHORIZED, **INVALID})
def list_jobs(
    store: StoreDep,
    who: OwnerDep,
    status: Annotated[
        # Literal of a tuple made of STATUSES: FastAPI reads its values, mypy takes literals only.
        Literal[("", *STATUSES)] | None,  # type: ignore[valid-type]
        Query(description=f"only jobs of this status: one of {', '.join(STATUSES)}; empty or absent: all"),
    ] = None,
    limit: Annotated[int, Query(ge=1, le=MAX_LIMIT, description="jobs per page")] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET, description="jobs skipped (newest first)")] = 0,
) -> JSONResponse:
    """The caller's jobs, newest first, without their results. ``status=`` (empty, as a form sends an
    unset field) is no filter. Out-of-range ``limit`` or ``offset`` is a 422 naming both bounds."""
    jobs, total = store.list(status or None, limit, offset, who)
    items = [job_document(j, with_result=False) for j in jobs]
    return JSONResponse({"items": items, "total": total, "limit": limit, "offset": offset})


@router.get("/{job_id}", response_model=JobDocument, responses={**UNAUTHORIZED, **NOT_FOUND})
async def get_job(job: JobDep) -> JSONResponse:
    """The job, with its result once it has ended (answered on the event loop: no thread hop)."""
    return JSONResponse(job_document(job))


@router.post(
    "/{job_id}/cancel",
    response_model=JobDocument,
    responses={**UNAUTHORIZED, **NOT_FOUND, 409: problem_doc("the job has finished"), **UNAVAILABLE},
)
def cancel_job(job: JobDep, store: StoreDep, runner: RunnerDep, who: OwnerDep) -> JSONResponse:
    """queued or running -> cancelled; a running case stops within about one simulated period."""
    job_id = job["id"]
    if not runner.cancel(job_id):
        ended = store.get(job_id, who)
        if ended is None:  # it had ended, and was deleted meanwhile
            raise Problem(404, f"no job {shown(job_id)}")
        status = ended["status"]
        raise Problem(409, f"job {job_id} is {status}: only queued or running jobs can be cancelled")
    return JSONResponse(job_document(store.get(job_id, who) or job))


@router.delete(
    "/{job_id}",
    status_code=204,
    responses={**UNAUTHORIZED, **NOT_FOUND, 409: problem_doc("the job is queued or running"), **UNAVAILABLE},
)
def delete_job(job: JobDep, store: StoreDep, who: OwnerDep) -> Response:
    """Remove an ended job (its body may then run anew)."""
    if not store.delete(job["id"], who):
        raise Problem(409, f"job {job['id']} is {job['status']}: cancel it first, or wait until it finishes")
    return Response(status_code=204)
