"""The runner hands work over in batches: the results of cases that finish while its writer thread is
busy are fetched with one gather, and each job is still written exactly as if they had come one by one
(a Runner with the stand-in Dask client of tests/support/runners.py; results of the linear method)."""

from __future__ import annotations

import threading

from support.runners import close, flush, linear_sweep, make_runner, new_job, real_result


def test_results_that_finish_together_are_gathered_at_once_and_written_in_full(tmp_path):
    runner = make_runner(tmp_path / "jobs.sqlite3")
    try:
        runner.recover()
        sweep = linear_sweep(runner.store)
        single = new_job(runner.store, spec={"gait": {"amplitude": 0.07}, "numerics": {"method": "linear"}})
        runner.submit(sweep)
        runner.submit(single)
        futures = runner.client.submitted
        assert len(futures) == 5
        busy = threading.Event()
        runner.writer.submit(busy.wait)  # the writer is busy while every case finishes
        results = [real_result(fut.spec_json) for fut in futures]
        for fut, res in zip(futures, results, strict=True):
            fut.finish(res)
        busy.set()
        flush(runner)
        assert runner.client.gathered == 5  # one gather of all five
        done, one = runner.store.get(sweep["id"]), runner.store.get(single["id"])
        assert done["status"] == one["status"] == "succeeded"
        assert [c["A_star"] for c in done["result"]["cases"]] == [r["A_star"] for r in results[:4]]
        assert done["result"]["fit"]["n_cases"] == 4
        assert one["result"]["A_star"] == results[4]["A_star"]
        assert one["started_at"] is not None and one["progress"] == 1.0
    finally:
        close(runner)


def test_a_result_that_finishes_alone_is_asked_of_its_future(tmp_path):
    runner = make_runner(tmp_path / "jobs.sqlite3")
    try:
        runner.recover()
        job = new_job(runner.store)
        runner.submit(job)
        (fut,) = runner.client.submitted
        fut.finish(real_result(fut.spec_json))
        flush(runner)
        assert runner.client.gathered == 0  # no gather for one future
        assert runner.store.get(job["id"])["status"] == "succeeded"
    finally:
        close(runner)


def test_a_result_that_cannot_be_written_leaves_the_others_of_its_batch_written(tmp_path, monkeypatch):
    runner = make_runner(tmp_path / "jobs.sqlite3")
    try:
        runner.recover()
        specs = [{"gait": {"amplitude": a}, "numerics": {"method": "linear"}} for a in (0.05, 0.06, 0.07)]
        jobs = [new_job(runner.store, spec=spec) for spec in specs]
        for job in jobs:
            runner.submit(job)
        futures = runner.client.submitted
        write = runner.collector.write_finished

        def broken_for_the_first(job_id, state):  # an unexpected error while writing one job
            if job_id == jobs[0]["id"]:
                raise RuntimeError("a bug")
            write(job_id, state)

        monkeypatch.setattr(runner.collector, "write_finished", broken_for_the_first)
        busy = threading.Event()
        runner.writer.submit(busy.wait)
        for fut in futures:
            fut.finish(real_result(fut.spec_json))
        busy.set()
        flush(runner)
        statuses = [runner.store.get(job["id"])["status"] for job in jobs]
        assert statuses == ["queued", "succeeded", "succeeded"]  # the error stops its own job only
    finally:
        close(runner)
