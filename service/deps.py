"""The routes' dependencies, as ``Annotated`` aliases: the settings, the job store, the runner and
the submissions' intake of the app (made by :func:`.app.create_app` and its lifespan: the runner is
the :class:`.runner_process.RunnerProcess` that speaks for the runner process, or the inline
:class:`.runner.Runner`), the caller (API-key check) and the caller's job.
"""

from __future__ import annotations

import hashlib
import hmac
from typing import Annotated

from fastapi import Depends, Request

from .intake import Intake
from .problems import Problem, shown
from .rows import JobRow
from .runner import Runner
from .runner_process import RunnerProcess
from .settings import Settings
from .store import JobStore

# The dependencies are coroutines: FastAPI runs a plain function dependency in its thread pool, a
# thread hop per dependency per request that costs more than the work while the workers keep both
# cores busy (docs/BENCHMARKS.md, REST service). None of them blocks: the job read is one indexed
# SELECT on the store's own read connection (WAL: no writer holds it up).


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_store(request: Request) -> JobStore:
    return request.app.state.store


async def get_runner(request: Request) -> Runner | RunnerProcess:
    return request.app.state.runner


async def get_intake(request: Request) -> Intake:
    return request.app.state.intake


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
RunnerDep = Annotated[Runner | RunnerProcess, Depends(get_runner)]
IntakeDep = Annotated[Intake, Depends(get_intake)]


def caller(request: Request, settings: Settings) -> str:
    """The caller's identity: '' without authentication, else a digest of its API key (a bearer
    token or an X-API-Key header). Problem 401 if API keys are configured and it has none of them."""
    if not settings.api_keys:
        return ""
    auth = request.headers.get("authorization", "")
    token = auth.removeprefix("Bearer ").strip() if auth.startswith("Bearer ") else ""
    token = token or request.headers.get("x-api-key", "")
    # Compared as bytes: compare_digest refuses str with non-ASCII characters (a header may hold them).
    if not any(hmac.compare_digest(token.encode(), k.encode()) for k in settings.api_keys):
        raise Problem(401, "missing or unknown API key", headers={"WWW-Authenticate": "Bearer"})
    return hashlib.sha256(token.encode()).hexdigest()[:16]


async def get_owner(request: Request, settings: SettingsDep) -> str:
    return caller(request, settings)


OwnerDep = Annotated[str, Depends(get_owner)]


async def get_job(job_id: str, store: StoreDep, who: OwnerDep) -> JobRow:
    """The caller's job ``job_id`` as the store holds it; Problem 404 if there is none."""
    job = store.get(job_id, who)
    if job is None:
        raise Problem(404, f"no job {shown(job_id)}")  # shown: an id of 100 kB is cut
    return job


JobDep = Annotated[JobRow, Depends(get_job)]
