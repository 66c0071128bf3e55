"""GET /v1/jobs/{id}/events: server-sent events of a job's progress and status changes."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator

from fastapi import APIRouter, Request
from fastapi.responses import StreamingResponse

from ..deps import JobDep, OwnerDep, StoreDep
from ..problems import NOT_FOUND, UNAUTHORIZED
from ..rows import FINISHED, JobRow

router = APIRouter(prefix="/v1/jobs")

# How often the stream looks at the store [s], and how often it sends a keep-alive comment [s].
EVENTS_POLL = 0.2
EVENTS_KEEPALIVE = 15.0


def _frame(event: str, job: JobRow) -> str:
    data = {"id": job["id"], "status": job["status"], "progress": job["progress"]}
    return f"event: {event}\ndata: {json.dumps(data)}\n\n"


@router.get(
    "/{job_id}/events",
    response_class=StreamingResponse,
    responses={
        200: {"content": {"text/event-stream": {}}, "description": "server-sent events"},
        **UNAUTHORIZED,
        **NOT_FOUND,
    },
)
async def job_events(request: Request, job: JobDep, store: StoreDep, who: OwnerDep) -> StreamingResponse:
    """Server-sent events: `status` when the status changes, `progress` when the progress does;
    data {"id", "status", "progress"}. The stream ends after a terminal status has been sent."""
    job_id = job["id"]

    async def stream() -> AsyncIterator[str]:
        current = job
        last_status, last_progress = current["status"], current["progress"]
        yield _frame("status", current)
        idle = 0.0
        while current["status"] not in FINISHED:
            if await request.is_disconnected():
                return
            await asyncio.sleep(EVENTS_POLL)
            now = store.get(job_id, who)  # on the loop, as the job dependency reads (deps.py)
            if now is None:  # deleted meanwhile (only possible once finished)
                return
            current = now
            if current["progress"] != last_progress and current["status"] not in FINISHED:
                last_progress = current["progress"]
                idle = 0.0
                yield _frame("progress", current)
            if current["status"] != last_status:
                last_status, last_progress = current["status"], current["progress"]
                idle = 0.0
                yield _frame("status", current)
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
