"""Runs accepted jobs on Dask: an embedded LocalCluster or an existing scheduler.

One Dask task per simulation; a sweep is one task per case, fitted here when the last one is back.
Tasks report progress through worker events (topic ``flexswim-progress``) and poll a
``distributed.Event`` for cancellation from the progress callback of :func:`fmu.steady.run`, so a
running job stops within about one simulated period (queued tasks are simply cancelled).
The store stays the source of truth: at start-up every unfinished job is submitted again, up to
``max_attempts`` runs.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from fmu import __version__
from fmu.schema import Spec

from .settings import Settings
from .store import JobStore

log = logging.getLogger("flexswim.service")

TOPIC = "flexswim-progress"
# A task checks for cancellation and reports progress at most this often [s].
POLL_INTERVAL = 0.2


class JobCancelled(Exception):
    """Raised inside the progress callback to stop a cancelled run."""


def cancel_event_name(job_id: str) -> str:
    return f"flexswim-cancel-{job_id}"


def job_key(body: dict) -> str:
    """Content hash of a normalised job body and the model version: the job's identity."""
    canonical = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(f"{__version__}\n{canonical}".encode()).hexdigest()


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


# -- the task (runs in a Dask worker; must stay importable) ------------------------------------------
class TimeLimit(Exception):
    """Raised inside the progress callback when a case has run longer than its time limit."""


def run_case_task(
    job_id: str, case: int, spec_json: str, figure: bool = False, time_limit: float | None = None
) -> dict:
    """Run one spec to steady state in a worker. Never raises: a failure, a cancellation or the time
    limit is a result. With ``figure`` the result carries the data of the transient figure under
    "_figures" (the runner moves it into the store's figure table)."""
    from distributed import Event, get_worker

    from fmu.steady import run

    worker = get_worker()
    cancelled = Event(cancel_event_name(job_id))
    t = time.perf_counter()
    last = [-math.inf]

    def progress(fraction: float, message: str = "") -> None:
        if time_limit is not None and time.perf_counter() - t > time_limit:
            raise TimeLimit(f"time limit of {time_limit:g} s exceeded ({message or 'starting'})")
        now = time.monotonic()
        if now - last[0] < POLL_INTERVAL:
            return
        last[0] = now
        if cancelled.is_set():
            raise JobCancelled
        worker.log_event(TOPIC, {"job": job_id, "case": case, "progress": fraction})

    try:
        progress(0.0)
        result = run(Spec.model_validate_json(spec_json), progress=progress, keep_simulation=figure)
    except JobCancelled:
        return {"cancelled": True}
    except Exception as exc:  # a worker reports, it does not crash
        return {
            "converged": False,
            "failure": f"{type(exc).__name__}: {exc}",
            "wall_time": time.perf_counter() - t,
        }
    figures = {}
    if figure:
        from fmu.plots import run_plot_data

        try:
            figures["transient"] = jsonable(run_plot_data(result))  # drawn when first asked for
        except Exception:  # noqa: BLE001 - a figure that cannot be made leaves the result intact
            log.exception("job %s: transient figure", job_id)
        del result["simulation"]
    return jsonable(result) | {"_figures": figures}


def sweep_figure_bytes(cases: list[dict], fit: dict) -> dict[str, bytes]:
    """The sweep figures of fmu.figures as {name: PNG bytes}."""
    from fmu.figures import sweep_figures

    with tempfile.TemporaryDirectory(prefix="flexswim-figures-") as tmp:
        return {p.stem: p.read_bytes() for p in sweep_figures(cases, fit, tmp)}


# -- the service side ----------------------------------------------------------------------------------
@dataclass
class _Running:
    """The futures of one job and what has come back."""

    kind: str
    cases: list[dict]
    futures: list = field(default_factory=list)
    results: dict[int, dict] = field(default_factory=dict)
    progress: dict[int, float] = field(default_factory=dict)


class Runner:
    """Submits jobs of a JobStore to Dask and writes their progress and results back."""

    def __init__(self, store: JobStore, settings: Settings):
        self.store, self.settings = store, settings
        self.client = self.cluster = None
        self._jobs: dict[str, _Running] = {}
        self._lock = threading.Lock()
        self._closing = False
        # Progress writes leave the Dask client's event loop through this thread.
        self._writer = ThreadPoolExecutor(1, thread_name_prefix="flexswim-store")

    # -- life cycle --------------------------------------------------------------------------------
    def start(self) -> None:
        """Connect (or start the embedded cluster) and resubmit unfinished jobs. Blocking: call it
        off the event loop."""
        from fmu.sweep import _client

        self.client, self.cluster = _client(self.settings.scheduler, self.settings.workers)
        self.client.subscribe_topic(TOPIC, self._on_event)
        self.recover()

    def stop(self) -> None:
        self._closing = True  # results arriving from here on are not written: the jobs get rerun
        if self.client is not None:
            try:
                self.client.unsubscribe_topic(TOPIC)
            except Exception:  # noqa: BLE001 - shutting down anyway
                pass
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self._writer.shutdown(wait=True)

    def recover(self) -> None:
        """Resubmit the jobs a previous process left queued or running, within max_attempts."""
        for job in self.store.unfinished():
            if job["status"] == "running":
                if job["attempts"] >= self.settings.max_attempts:
                    self.store.finish(
                        job["id"],
                        "failed",
                        error=f"gave up after {job['attempts']} attempts (the service stopped while it ran)",
                    )
                    continue
                self.store.requeue(job["id"])
            log.info("resubmitting job %s", job["id"])
            self.submit(job)

    def workers(self) -> int:
        if self.client is None:
            return 0
        try:
            return len(self.client.scheduler_info(n_workers=-1)["workers"])
        except Exception:  # noqa: BLE001 - a health check must answer
            return 0

    # -- jobs --------------------------------------------------------------------------------------
    def submit(self, job: dict) -> None:
        """Submit a queued job: one task per case (a simulation is one case)."""
        body = job["body"]
        cases = [{"spec": body["spec"]}] if job["kind"] == "simulation" else body["cases"]
        state = _Running(job["kind"], cases)
        with self._lock:
            self._jobs[job["id"]] = state
        for i, case in enumerate(cases):
            fut = self.client.submit(
                run_case_task,
                job["id"],
                i,
                json.dumps(case["spec"]),
                job["kind"] == "simulation",
                self.settings.case_time_limit,
                key=f"flexswim-{job['id']}-{i}-{time.time_ns()}",
                pure=False,
            )
            state.futures.append(fut)
            # Results are written (and sweeps fitted and drawn) on the writer thread, never on the
            # Dask client's event loop.
            fut.add_done_callback(lambda f, job_id=job["id"], i=i: self._later(self._on_done, job_id, i, f))

    def cancel(self, job_id: str) -> bool:
        """queued/running -> cancelled; stops its tasks (False if it had finished)."""
        if not self.store.finish(job_id, "cancelled", error="cancelled by request"):
            return False
        with self._lock:
            state = self._jobs.pop(job_id, None)
        if state is not None and self.client is not None:
            from distributed import Event

            Event(cancel_event_name(job_id), client=self.client).set()
            for fut in state.futures:
                fut.cancel()
        return True

    # -- callbacks ---------------------------------------------------------------------------------
    def _later(self, fn, *args) -> None:
        """Run fn(*args) on the writer thread (the one thread that writes results), logging failures."""

        def guarded() -> None:
            try:
                fn(*args)
            except Exception:  # noqa: BLE001 - a store error must be seen, and must not stop the thread
                log.exception("writer: %s%s", fn.__name__, args[:2])

        if not self._closing:
            try:
                self._writer.submit(guarded)
            except RuntimeError:  # shut down meanwhile: the job is rerun at the next start
                pass

    def _on_event(self, event: tuple) -> None:
        _, msg = event
        self._later(self._progress, msg["job"], msg["case"], msg["progress"])

    def _progress(self, job_id: str, case: int, fraction: float) -> None:
        with self._lock:
            state = self._jobs.get(job_id)
            if state is None:
                return
            state.progress[case] = fraction
            total = (len(state.results) + sum(state.progress.values())) / len(state.cases)
        self.store.mark_running(job_id)
        self.store.set_progress(job_id, min(total, 0.99))

    def _on_done(self, job_id: str, case: int, fut) -> None:
        if self._closing or fut.cancelled():
            return
        try:
            res = fut.result()
        except Exception as exc:  # e.g. KilledWorker after repeated worker deaths
            res = {"converged": False, "failure": f"worker failed: {type(exc).__name__}: {exc}"}
        if res.get("cancelled"):
            return
        with self._lock:
            state = self._jobs.get(job_id)
            if state is None:
                return
            state.results[case] = res
            state.progress.pop(case, None)
            done = len(state.results) == len(state.cases)
            if done:
                self._jobs.pop(job_id, None)
        if not done:
            self._progress(job_id, case, 0.0)
            return
        self.store.mark_running(job_id)  # a job may finish before its first progress event arrives
        try:
            self._finish(job_id, state)
        except Exception as exc:  # noqa: BLE001 - a bug in the fit must not leave the job running
            log.exception("job %s", job_id)
            self.store.finish(job_id, "failed", error=f"{type(exc).__name__}: {exc}")

    def _finish(self, job_id: str, state: _Running) -> None:
        from distributed import Event

        if state.kind == "simulation":
            res = dict(state.results[0])
            figures = res.pop("_figures", None) or {}
            if res.get("St") is None and res.get("failure"):
                self.store.finish(job_id, "failed", result=jsonable(res), error=res["failure"])
            else:
                self.store.finish(job_id, "succeeded", result=jsonable(res), figures=figures)
        else:
            from fmu.sweep import classify, fit_cases

            cases = []
            for i, case in enumerate(state.cases):
                spec = Spec.model_validate(case["spec"])
                res = dict(state.results[i])
                res.pop("_figures", None)
                res.setdefault("spec", case["spec"])
                res["study"] = case.get("study") or classify(spec)
                res["hash"] = spec.content_hash(__version__)
                cases.append(res)
            fit = fit_cases(cases)
            try:
                figures = sweep_figure_bytes(cases, fit)
            except Exception:  # noqa: BLE001 - the numbers matter more than the pictures
                log.exception("job %s: sweep figures", job_id)
                figures = {}
            self.store.finish(
                job_id, "succeeded", result=jsonable({"cases": cases, "fit": fit}), figures=figures
            )
        try:
            Event(cancel_event_name(job_id), client=self.client).clear()
        except Exception:  # noqa: BLE001 - only tidying the scheduler
            pass
