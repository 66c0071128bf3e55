"""Two or more service Runners on one job store without Dask: a stand-in for the Dask client that
records submissions and resolves futures on demand, and the helpers of the lease and partial-result
tests (tests/service/test_ownership.py, test_partial_results.py)."""

from __future__ import annotations

import sqlite3
from contextlib import closing

from flexswim.service.models import job_key, normalise_body
from flexswim.service.runner import Runner
from flexswim.service.settings import Settings
from flexswim.service.store import JobStore

LINEAR = {"numerics": {"method": "linear"}}
AMPLITUDES = (0.04, 0.06, 0.08, 0.10)  # the cases of linear_sweep


# -- a stand-in for the Dask client: records submissions, resolves futures on demand -----------------
class FakeFuture:
    def __init__(self, job_id: str, case: int, spec_json: str):
        self.job_id, self.case, self.spec_json = job_id, case, spec_json
        self._callbacks, self._cancelled, self._result = [], False, None

    def add_done_callback(self, fn) -> None:
        self._callbacks.append(fn)

    def cancel(self) -> None:
        self._cancelled = True
        for fn in self._callbacks:
            fn(self)

    def cancelled(self) -> bool:
        return self._cancelled

    @property
    def status(self) -> str:  # as Dask's: what the runner's batched gather looks at
        return "cancelled" if self._cancelled else "pending" if self._result is None else "finished"

    def result(self) -> dict:
        return self._result

    def finish(self, result: dict) -> None:
        self._result = result
        for fn in self._callbacks:
            fn(self)


class FakeClient:
    status = "running"

    def __init__(self):
        self.submitted: list[FakeFuture] = []
        self.gathered = 0  # futures whose results were asked for with gather

    def submit(self, fn, job_id, case, spec_json, *args, **kwargs) -> FakeFuture:
        fut = FakeFuture(job_id, case, spec_json)
        self.submitted.append(fut)
        return fut

    def map(self, fn, job_ids, cases, spec_jsons, *args, **kwargs) -> list[FakeFuture]:
        return [self.submit(fn, j, c, s) for j, c, s in zip(job_ids, cases, spec_jsons, strict=True)]

    def gather(self, futures: list[FakeFuture]) -> list[dict]:
        self.gathered += len(futures)
        return [f.result() for f in futures]

    def subscribe_topic(self, *args) -> None:
        pass

    def unsubscribe_topic(self, *args) -> None:
        pass

    def close(self) -> None:
        pass


def make_runner(db, **settings) -> Runner:
    """A Runner on its own connection to the store ``db``, with a FakeClient; cancel events recorded."""
    runner = Runner(JobStore(db), Settings(db=db, workers=1, **settings))
    runner.client = FakeClient()
    runner.cancel_events = []
    runner.stopper.set_cancel_event = runner.cancel_events.append
    return runner


def flush(runner: Runner) -> None:
    """Wait until the runner's writer thread has done what was handed to it."""
    runner.writer.submit(lambda: None).result(timeout=30)


def close(*runners: Runner) -> None:
    for r in runners:
        r.stop()
        r.store.close()


def new_job(store: JobStore, spec: dict | None = None, kind: str = "simulation", cases=None) -> dict:
    doc = {"kind": kind, "spec": spec or LINEAR} if kind == "simulation" else {"kind": kind, "cases": cases}
    body = normalise_body(doc)
    job, created = store.create(kind, body, job_key(body))
    assert created
    return job


def linear_sweep(store: JobStore) -> dict:
    """A sweep job of the linear method over AMPLITUDES, created in ``store``."""
    cases = [{"gait": {"amplitude": a}, "numerics": {"method": "linear"}} for a in AMPLITUDES]
    return new_job(store, kind="sweep", cases=cases)


def expire_leases(db, job_id: str) -> None:
    """As if the lease holder had stopped heartbeating long ago."""
    with closing(sqlite3.connect(db)) as raw, raw:
        raw.execute("UPDATE jobs SET lease_expires = 0 WHERE id = ?", (job_id,))


def real_result(spec_json: str) -> dict:
    from flexswim.fmu.studies.sweep import run_case

    return run_case(spec_json).document() | {"_figures": {}}
