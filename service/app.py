"""The REST service (FastAPI), prefix /v1: the app factory and its lifespan.

Run it with ``flexswim serve`` (:mod:`.serve`: the API process and, by default, its job runner in a
child process, to which the embedded cluster belongs) or ``uvicorn --factory
flexswim.service.app:create_app``. The routes are in :mod:`.routes` (one module per concern), their
dependencies in :mod:`.deps`, the job models in :mod:`.models` (the documents answered in
:mod:`.documents`), the RFC 9457 errors in :mod:`.problems`, the job store in :mod:`.store` (made of
the repositories of :mod:`.job_repository`, :mod:`.leases`, :mod:`.figure_store`, :mod:`.servers`;
submissions stored in batches by :mod:`.intake`), the Dask orchestrator in :mod:`.runner` (the hub of
its rooms), the runner's own process in :mod:`.runner_process` and the worker-side task in
:mod:`.tasks`.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from functools import partial

from fastapi import FastAPI
from fastapi_offline import FastAPIOffline
from flexswim.fmu import __version__

from . import problems
from .intake import Intake
from .routes import events, figures, health, jobs, web
from .runner import Runner
from .runner_process import RunnerProcess
from .settings import Settings
from .store import JobStore


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Open the job store and start the runner (settings.runner: a child process, or threads of
    this one) and its Dask cluster: a few seconds, off the event loop; it takes over the unfinished
    jobs no live server holds a lease of, see :mod:`.runner`. Stop both at shutdown (the runner
    releases its leases). Submissions are stored by the intake's thread (:mod:`.intake`), in
    batches. ``flexswim serve`` has bound its port before this runs, so a busy port
    touches no job."""
    settings: Settings = app.state.settings
    store = JobStore(settings.db)
    runner = (RunnerProcess if settings.runner == "process" else Runner)(store, settings)
    await asyncio.to_thread(runner.start)
    intake = Intake(store, runner, settings.max_queued)
    intake.start()
    app.state.store, app.state.runner, app.state.intake = store, runner, intake
    try:
        yield
    finally:
        await asyncio.to_thread(intake.stop)  # every submission waiting is answered first
        await asyncio.to_thread(runner.stop)
        store.close()


# Where the docs pages' assets are served (fastapi-offline's static folder).
DOCS_STATIC = "/docs-static"


def create_app(settings: Settings | None = None) -> FastAPI:
    """The FastAPI app of ``settings`` (default: from the environment, FLEXSWIM_*)."""
    # /docs (Swagger UI) and /redoc load their scripts, styles and icon from this package's
    # dependency fastapi-offline (mounted at DOCS_STATIC), never from a CDN: the service may run on an
    # air-gapped cluster. Swagger UI's validator badge would fetch validator.swagger.io: off.
    app = FastAPIOffline(
        title="flexswim",
        version=__version__,
        description="Self-propelled flexible swimmer: steady-state simulations and sweeps as jobs.",
        lifespan=lifespan,
        exception_handlers=problems.HANDLERS,
        static_url=DOCS_STATIC,
        swagger_ui_parameters={"validatorUrl": None},
    )
    app.state.settings = settings or Settings()
    for module in (health, jobs, events, figures, web):
        app.include_router(module.router)
    # FastAPI's documented way to extend its document: replace the app's openapi method.
    app.openapi = partial(problems.openapi, app)  # type: ignore[method-assign]
    return app
