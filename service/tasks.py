"""The worker side: the Dask task that runs one case of a job (settings.task names it).

It runs in a Dask worker process (spawned: it must stay importable as
``flexswim.service.tasks:run_case_task``) and imports nothing of the service but this module. It
reports progress through worker events (topic :data:`TOPIC`) and stops when the job's
``distributed.Event`` (:func:`cancel_event_name`) is set, within about one simulated period.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

log = logging.getLogger("flexswim.service")

TOPIC = "flexswim-progress"
ANIMATION = "_animation"  # the stored GIF of a job that asked for one (GET /v1/jobs/{id}/animation)
# The figure-table name of a simulation's time series (HDF5 bytes); a leading _ keeps it out of the
# job's figure list.
TIMESERIES = "_timeseries"
# A task checks for cancellation this often [s] (in a watcher thread), and reports progress at most
# every PROGRESS_INTERVAL (each report is a message through the scheduler and a store write).
POLL_INTERVAL = 0.2
PROGRESS_INTERVAL = 0.5


class JobCancelled(Exception):
    """Raised inside the progress callback to stop a cancelled run."""


class TimeLimit(Exception):
    """Raised inside the progress callback when a case has run longer than its time limit."""


def cancel_event_name(job_id: str) -> str:
    """The name of the ``distributed.Event`` that cancels job ``job_id`` when set."""
    return f"flexswim-cancel-{job_id}"


def jsonable(obj: Any) -> Any:
    """obj with non-finite floats as None and numpy values as Python ones (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):
        return jsonable(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def run_case_task(
    job_id: str, case: int, spec_json: str, figure: bool | str = False, time_limit: float | None = None
) -> dict:
    """Run one spec to steady state in a worker. Never raises: a failure, a cancellation or the time
    limit (wall time [s]; None: none) is a result. With ``figure`` the result carries the data of the
    transient figure under "_figures" (the runner moves it into the store's figure table), and
    "_cancel_event" says whether the scheduler was asked about the job's cancel event (a task
    shorter than POLL_INTERVAL never asks, and leaves nothing there to tidy). ``figure`` = "animate"
    also records the wake and stores its animation (a GIF, under ANIMATION)."""
    from distributed import Event, get_client, get_worker
    from flexswim.fmu.studies.sweep import run_case

    worker = get_worker()
    cancel_event = Event(cancel_event_name(job_id), client=get_client())  # bound here: used in a thread
    # Event.is_set() is a round trip to the scheduler: a watcher thread makes it, so that the
    # computation itself only reads a local flag (and does not wait on the scheduler every 0.2 s).
    cancelled, finished, polled = threading.Event(), threading.Event(), threading.Event()

    def watch() -> None:
        while not finished.wait(POLL_INTERVAL):
            try:
                polled.set()  # the scheduler now holds an entry for the event: the runner tidies it
                if cancel_event.is_set():
                    cancelled.set()
                    return
            except Exception:  # noqa: BLE001 - scheduler away: the runner resubmits if need be
                pass

    threading.Thread(target=watch, name=f"flexswim-cancel-{job_id}", daemon=True).start()
    t = time.perf_counter()
    last = [-math.inf]

    def progress(fraction: float, message: str = "") -> None:
        if cancelled.is_set():
            raise JobCancelled
        if time_limit is not None and time.perf_counter() - t > time_limit:
            raise TimeLimit(f"time limit of {time_limit:g} s exceeded ({message or 'starting'})")
        now = time.monotonic()
        if now - last[0] < PROGRESS_INTERVAL:
            return
        last[0] = now
        worker.log_event(TOPIC, {"job": job_id, "case": case, "progress": fraction})

    try:
        progress(0.0)
        # The one case runner of the sweeps: a failure (the time limit included) is a result.
        recorder = None
        if figure == "animate":
            from flexswim.fmu.studies.animation import WakeRecorder

            recorder = WakeRecorder()
        result = run_case(
            spec_json,
            progress=progress,
            keep_simulation=bool(figure),
            reraise=(JobCancelled,),
            observe=recorder,
        )
    except JobCancelled:
        return {"cancelled": True}
    finally:
        finished.set()
    figures = {}
    sim = result.simulation
    if figure and sim is not None:  # a failed run has no transient to draw
        from flexswim.fmu.studies import timeseries
        from flexswim.fmu.studies.plots import run_plot_data

        try:
            figures["transient"] = jsonable(run_plot_data(result))  # drawn when first asked for
        except Exception:  # noqa: BLE001 - a figure that cannot be made leaves the result intact
            log.exception("job %s: transient figure", job_id)
        try:  # the time series, as HDF5 bytes (GET /v1/jobs/{id}/timeseries): stored, not listed
            series = timeseries.series_from_simulation(sim)
            figures[TIMESERIES] = timeseries.timeseries_bytes(
                series, sim.spec, "hdf5", timeseries.wake_snapshot(sim)
            )
        except Exception:  # noqa: BLE001 - as for the figure
            log.exception("job %s: time series", job_id)
        gif = _animation(recorder, sim, job_id) if recorder is not None and recorder.frames else None
        if gif is not None:
            figures[ANIMATION] = gif
    doc = result.document()
    doc["worker"] = worker.address  # provenance: which Dask worker computed it
    return jsonable(doc) | {"_figures": figures, "_cancel_event": polled.is_set()}


def _animation(recorder: Any, sim: Any, job_id: str) -> bytes | None:
    """The recorder's frames as GIF bytes (None, logged, if they cannot be drawn)."""
    import tempfile
    from pathlib import Path

    from flexswim.fmu.studies.animation import write_animation

    try:
        with tempfile.TemporaryDirectory(prefix="flexswim-animation-") as tmp:
            path = Path(tmp) / "wake.gif"
            write_animation(recorder, path, sim)
            return path.read_bytes()
    except Exception:  # noqa: BLE001 - an animation that cannot be made leaves the result intact
        log.exception("job %s: animation", job_id)
        return None
