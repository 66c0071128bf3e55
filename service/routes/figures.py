"""A job's figures and data: GET /v1/jobs/{id}/figures (their names), /v1/jobs/{id}/figures/{name}.png,
a simulation's time series, GET /v1/jobs/{id}/timeseries (CSV or HDF5), and the animation of its
wake, GET /v1/jobs/{id}/animation (a GIF, for a simulation submitted with "animate": true)."""

from __future__ import annotations

import re
from typing import Literal

from fastapi import APIRouter, Query, Response

from ..deps import JobDep, OwnerDep, StoreDep
from ..problems import INVALID, NOT_FOUND, UNAUTHORIZED, Problem, problem_doc, shown
from ..tasks import ANIMATION, TIMESERIES

router = APIRouter(prefix="/v1/jobs")

FIGURE_NAME = re.compile(r"[a-z0-9][a-z0-9_]{0,63}")  # a leading _ names stored data, not a figure
TIMESERIES_TYPES = {"csv": "text/csv; charset=utf-8", "hdf5": "application/x-hdf5"}


@router.get("/{job_id}/figures", responses={**UNAUTHORIZED, **NOT_FOUND})
def list_figures(job: JobDep, store: StoreDep) -> dict:
    """The job's figures: `transient` for a simulation (speed transient and a body/wake snapshot),
    the sweep figures of studies.figures for a sweep (those its cases have data for). Written when the
    job succeeds. `animation`: the URL of its wake's animation, or null if it has none."""
    names = store.figure_names(job["id"])
    animation = ANIMATION in store.figure_names(job["id"], data=True)
    return {
        "names": names,
        "urls": [f"/v1/jobs/{job['id']}/figures/{n}.png" for n in names],
        "animation": f"/v1/jobs/{job['id']}/animation" if animation else None,
    }


@router.head("/{job_id}/figures/{name}.png", include_in_schema=False)
@router.get(
    "/{job_id}/figures/{name}.png",
    response_class=Response,
    responses={
        200: {"content": {"image/png": {}}, "description": "the figure"},
        **UNAUTHORIZED,
        404: problem_doc("no such job, or no such figure (yet)"),
    },
)
def get_figure(job: JobDep, name: str, store: StoreDep, who: OwnerDep) -> Response:
    """The figure as PNG (drawn on the first request if it was stored as data)."""
    job_id = job["id"]
    if not FIGURE_NAME.fullmatch(name):
        raise Problem(404, f"figure name {shown(name)}: names are lower-case letters, digits and _")
    png = store.figure(job_id, name, who)
    if isinstance(png, dict):  # stored as data: draw it once (object API: safe in this thread)
        from flexswim.fmu.studies.plots import draw_run

        png = draw_run(png)
        store.save_drawn_figure(job_id, name, png)
    if png is None:
        names = store.figure_names(job_id)
        have = ", ".join(names) if names else f"none yet (the job is {job['status']})"
        raise Problem(404, f"job {job_id} has no figure {shown(name)}; it has: {have}")
    return Response(png, media_type="image/png", headers={"Cache-Control": "max-age=3600"})


@router.head("/{job_id}/timeseries", include_in_schema=False)
@router.get(
    "/{job_id}/timeseries",
    response_class=Response,
    responses={
        200: {
            "content": {t.split(";")[0]: {} for t in TIMESERIES_TYPES.values()},
            "description": "the series: t, U, V, x, y, thrust, lateral_force, drag, power, moment",
        },
        **UNAUTHORIZED,
        404: problem_doc("no such job, or no time series (not a simulation, or not finished)"),
        **INVALID,
    },
)
def get_timeseries(
    job: JobDep,
    store: StoreDep,
    who: OwnerDep,
    format: Literal["csv", "hdf5"] = Query("csv", description="csv (one # header line) or hdf5"),  # noqa: A002
) -> Response:
    """A simulation job's time series, one row per solver step (the same file as `flexswim simulate
    --timeseries run.csv` or `run.h5` writes for its spec; HDF5 adds the last wake and the body).
    Kept when the run has finished (converged or not); a sweep has none."""
    from flexswim.fmu.studies.timeseries import hdf5_to_csv

    data = store.figure(job["id"], TIMESERIES, who)
    if not isinstance(data, bytes):
        why = (
            "only a simulation job has one" if job["kind"] != "simulation" else f"the job is {job['status']}"
        )
        raise Problem(404, f"job {job['id']} has no time series: {why}")
    if format == "csv":
        data = hdf5_to_csv(data)
    name = f"{job['id']}.{'csv' if format == 'csv' else 'h5'}"
    return Response(
        data,
        media_type=TIMESERIES_TYPES[format],
        headers={"Content-Disposition": f'attachment; filename="{name}"', "Cache-Control": "max-age=3600"},
    )


@router.head("/{job_id}/animation", include_in_schema=False)
@router.get(
    "/{job_id}/animation",
    response_class=Response,
    responses={
        200: {"content": {"image/gif": {}}, "description": "the wake in motion, over the speed trace"},
        **UNAUTHORIZED,
        404: problem_doc("no such job, or no animation (not asked for, or not finished)"),
    },
)
def get_animation(job: JobDep, store: StoreDep, who: OwnerDep) -> Response:
    """The animation of a simulation job's wake (the body and its vortices coloured by circulation in
    a window that follows the swimmer, over the speed trace; 4 frames per beat period), as `flexswim
    simulate --animate wake.gif` draws it. There is one for a job submitted with ``"animate": true``,
    once it has finished."""
    data = store.figure(job["id"], ANIMATION, who)
    if not isinstance(data, bytes):
        if job["kind"] != "simulation":
            why = "only a simulation job has one"
        elif not job["body"].get("animate"):
            why = 'it was not asked for (submit with "animate": true)'
        else:
            why = f"the job is {job['status']}"
        raise Problem(404, f"job {job['id']} has no animation: {why}")
    return Response(data, media_type="image/gif", headers={"Cache-Control": "max-age=3600"})
