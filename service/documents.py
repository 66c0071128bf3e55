"""The job documents the service answers (GET /v1/jobs/{id}, GET /v1/jobs), as pydantic models for
the OpenAPI document, and the document of a store row."""

from __future__ import annotations

from typing import Any, Literal

from flexswim.fmu.model.results import CaseResult
from flexswim.fmu.studies.results import SweepResult
from pydantic import BaseModel, Field

from .rows import KINDS, STATUSES, JobRow

# Pagination of GET /v1/jobs: a page of at most MAX_LIMIT jobs, an offset of at most the largest
# integer every JSON client holds exactly (JavaScript's Number.MAX_SAFE_INTEGER, and a float in the
# OpenAPI document): far below SQLite's 2^63 - 1, past which the store raised OverflowError (a 500).
MAX_LIMIT, MAX_OFFSET = 500, 2**53 - 1


class JobDocument(BaseModel):
    """A job as GET /v1/jobs/{id} answers it (POST /v1/jobs adds ``deduplicated``). Times are ISO 8601
    in UTC with milliseconds."""

    id: str = Field(description="the job's id")
    # Literal of a tuple constant (kinds, statuses): pydantic reads its values, mypy takes literals only.
    kind: Literal[KINDS]  # type: ignore[valid-type]
    status: Literal[STATUSES]  # type: ignore[valid-type]
    progress: float = Field(ge=0.0, le=1.0, description="fraction done, 0 to 1 (1 once succeeded)")
    created_at: str = Field(description="when it was accepted")
    started_at: str | None = Field(description="when it started to run; null while queued")
    finished_at: str | None = Field(description="when it ended; null until then")
    result: CaseResult | SweepResult | None = Field(
        description="a simulation's CaseResult or a sweep's SweepResult once it has ended (a failed "
        "simulation's result says why); null before, and in listings"
    )
    error: str | None = Field(description="why it failed or was cancelled; null otherwise")
    converged: bool | None = Field(
        None,
        description="a simulation's result.converged once it has ended with a result (in listings too, "
        "where an unconverged run is visible without its result); null before, and for sweeps",
    )
    deduplicated: bool | None = Field(
        None,
        description="in the answer to a submission only: true if the body named a known job (no new run)",
    )


class JobList(BaseModel):
    """A page of jobs, newest first (without their results)."""

    items: list[JobDocument]
    total: int = Field(ge=0, description="jobs matching the filter, over all pages")
    limit: int = Field(ge=1, le=MAX_LIMIT, description="the page size asked for")
    offset: int = Field(ge=0, le=MAX_OFFSET, description="the jobs skipped")


def job_document(job: JobRow, with_result: bool = True) -> dict[str, Any]:
    """The JobDocument of a store row, as plain JSON (``with_result`` False: result null)."""
    doc: dict[str, Any] = {
        "id": job["id"],
        "kind": job["kind"],
        "status": job["status"],
        "progress": job["progress"],
        "created_at": job["created_at"],
        "started_at": job["started_at"],
        "finished_at": job["finished_at"],
        "result": job["result"] if with_result else None,
        "error": job["error"],
    }
    res = job["result"] if job["kind"] == "simulation" and isinstance(job["result"], dict) else {}
    doc["converged"] = res.get("converged") if isinstance(res.get("converged"), bool) else None
    return doc
