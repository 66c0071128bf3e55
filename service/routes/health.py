"""GET /healthz (the service, its Dask cluster and its store) and
GET /v1/presets (the named sweeps)."""

from __future__ import annotations

from fastapi import APIRouter
from flexswim.fmu import __version__
from flexswim.fmu.studies.presets import PRESETS, preset_cases

from ..deps import RunnerDep, StoreDep

router = APIRouter()


@router.get("/healthz")
def healthz(store: StoreDep, runner: RunnerDep) -> dict:
    """`workers`: Dask workers the scheduler knows of (0 while it cannot be reached; with the runner
    process, as it last reported them, at most about a second ago); `dask`: the runner's Dask client
    ('running' when connected; 'runner restarting' while a runner process that died is started
    again); `store`: ok or read-only; `active_jobs`: queued and running jobs."""
    return {
        "status": "ok",
        "version": __version__,
        "workers": runner.workers(),
        "dask": runner.dask_status(),
        "store": "read-only" if store.read_only else "ok",
        "active_jobs": store.count_active(),
    }


@router.get("/v1/presets")
def presets() -> list[dict]:
    """The presets a sweep job may name, with their numbers of cases (with and without `quick`)."""
    return [
        {"name": p, "cases": len(preset_cases(p)), "quick_cases": len(preset_cases(p, quick=True))}
        for p in PRESETS
    ]
