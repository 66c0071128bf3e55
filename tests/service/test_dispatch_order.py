"""The service hands a batch's cases to Dask costliest first (service/dispatch.py), as the local sweep
runner does: one Client.map per cost level, at a priority that follows the cost, and one Client.map
for a batch whose cases are all of one level. A Dispatcher on a RunnerState with the stand-in Dask
client of tests/support/runners.py, recording its map calls; the cost is a stand-in (the amplitude's
entry in a table) where the order is what is tested."""

from __future__ import annotations

import json

import pytest
from flexswim.service import dispatch
from flexswim.service.dispatch import Dispatcher, cost_level
from flexswim.service.running import RunnerState, Running
from support.loadtest import TINY
from support.runners import FakeClient

# A stand-in cost per amplitude: levels 12, 12, 5, 5 and 1 (a factor of two each).
COST = {0.05: 3.0, 0.2: 5000.0, 0.1: 40.0, 0.15: 4100.0, 0.12: 45.0}


class MapRecorder(FakeClient):
    """FakeClient recording each map call: its (job id, case, amplitude) triples and its priority."""

    def __init__(self, fail_after: int | None = None):
        super().__init__()
        self.maps: list[tuple[list[tuple[str, int, float | None]], int | None]] = []
        self.fail_after = fail_after  # map calls that succeed before the scheduler goes away

    def map(self, fn, job_ids, cases, spec_jsons, *args, priority=None, **kwargs):
        if self.fail_after is not None and len(self.maps) >= self.fail_after:
            raise OSError("the scheduler went away")
        amplitudes = [json.loads(s).get("gait", {}).get("amplitude") for s in spec_jsons]
        self.maps.append((list(zip(job_ids, cases, amplitudes, strict=True)), priority))
        return super().map(fn, job_ids, cases, spec_jsons, *args, **kwargs)

    def handed(self) -> list[tuple[str, int, float | None, int | None]]:
        """Every case handed over, in order, with its map call's priority."""
        return [(*call, priority) for calls, priority in self.maps for call in calls]


def make_dispatcher(client: FakeClient | None, jobs: dict[str, Running]) -> tuple[Dispatcher, list]:
    """A Dispatcher (not started: dispatch is called at once) of a runner running ``jobs``; the
    list it returns gets (job id, case, future) for each future on_future is told of."""
    state = RunnerState(server_id="test", fit=lambda cases: {}, client=client)
    state.jobs.update(jobs)
    told: list = []
    return Dispatcher(state, lambda *args: None, 60.0, lambda j, i, fut: told.append((j, i, fut))), told


def sweep(amplitudes, numerics=None) -> Running:
    return Running(
        "sweep", [{"spec": {"gait": {"amplitude": a}, "numerics": numerics or {}}} for a in amplitudes]
    )


def simulation(amplitude: float, numerics=None) -> Running:
    return Running("simulation", [{"spec": {"gait": {"amplitude": amplitude}, "numerics": numerics or {}}}])


@pytest.fixture
def stand_in_cost(monkeypatch):
    monkeypatch.setattr(dispatch, "estimated_cost", lambda spec: COST[spec.gait.amplitude])


def assert_every_future_recorded(disp: Dispatcher, client: FakeClient, told: list) -> None:
    jobs = disp.state.jobs
    recorded = {(j, i): fut for j, st in jobs.items() for i, fut in st.futures.items()}
    assert recorded.keys() == {(j, i) for j, st in jobs.items() for i in range(len(st.cases))}
    assert {(f.job_id, f.case): f for f in client.submitted} == recorded
    assert {(j, i): fut for j, i, fut in told} == recorded and len(told) == len(recorded)


def test_a_sweeps_cases_are_handed_over_costliest_first_at_priorities_that_follow_the_cost(stand_in_cost):
    amplitudes = [0.05, 0.2, 0.1, 0.15, 0.12]
    client = MapRecorder()
    disp, told = make_dispatcher(client, {"s": sweep(amplitudes)})
    disp.dispatch([("s", disp.state.jobs["s"])])
    handed = client.handed()
    # The costliest level first, the sweep's order within a level (0.1 before 0.12, both level 5).
    assert [a for _, _, a, _ in handed] == [0.2, 0.15, 0.1, 0.12, 0.05]
    assert [i for _, i, _, _ in handed] == [1, 3, 2, 4, 0]  # each case is its own
    priorities = [p for *_, p in handed]
    assert priorities == sorted(priorities, reverse=True)
    assert priorities == [cost_level(COST[a]) for _, _, a, _ in handed] == [12, 12, 5, 5, 1]
    assert [p for _, p in client.maps] == [12, 5, 1]  # one map call per level, the costliest first
    assert_every_future_recorded(disp, client, told)


def test_the_cases_of_a_batch_are_ordered_across_its_jobs(stand_in_cost):
    client = MapRecorder()
    jobs = {"a": sweep([0.05, 0.1]), "b": simulation(0.2), "c": sweep([0.12, 0.15])}
    disp, told = make_dispatcher(client, jobs)
    disp.dispatch(list(jobs.items()))
    assert [(j, a) for j, _, a, _ in client.handed()] == [
        ("b", 0.2),
        ("c", 0.15),
        ("a", 0.1),  # level 5, as c's 0.12: the batch's job order within a level
        ("c", 0.12),
        ("a", 0.05),
    ]
    assert [p for _, p in client.maps] == [12, 5, 1]
    assert_every_future_recorded(disp, client, told)


def test_equal_cost_single_case_jobs_go_in_one_map_call(monkeypatch):
    monkeypatch.setattr(dispatch, "estimated_cost", lambda spec: 1e6)
    client = MapRecorder()
    jobs = {f"j{n}": simulation(0.05 + 0.001 * n) for n in range(40)}
    disp, told = make_dispatcher(client, jobs)
    disp.dispatch(list(jobs.items()))
    ((calls, priority),) = client.maps
    assert priority == cost_level(1e6) == 19
    assert [(j, i) for j, i, _ in calls] == [(j, 0) for j in jobs]  # ties keep the batch's order
    assert_every_future_recorded(disp, client, told)


def test_the_load_generators_jobs_go_in_one_map_call_with_the_real_estimate():
    """Distinct amplitudes, one set of numerics (tests/support/loadtest.py's submissions): one cost
    level, so one Client.map, as the service's throughput relies on."""
    client = MapRecorder()
    jobs = {f"j{n}": simulation(0.05 + 1e-7 * n, TINY) for n in range(40)}
    disp, told = make_dispatcher(client, jobs)
    disp.dispatch(list(jobs.items()))
    ((calls, priority),) = client.maps
    assert len(calls) == 40 and priority > 0
    assert_every_future_recorded(disp, client, told)


def test_a_case_whose_cost_cannot_be_estimated_goes_last_at_level_0():
    """With the real estimate: a spec that does not parse and the linear method (cost 0) at level 0,
    after the vortex-lattice case; every case is still handed over."""
    client = MapRecorder()
    cases = [
        {"spec": {"gait": {"amplitude": "not a number"}}},
        {"spec": {"numerics": {"method": "linear"}}},
        {"spec": {"gait": {"amplitude": 0.1}, "numerics": TINY}},
    ]
    disp, told = make_dispatcher(client, {"s": Running("sweep", cases)})
    disp.dispatch([("s", disp.state.jobs["s"])])
    assert [([i for _, i, _ in calls], p) for calls, p in client.maps] == [
        ([2], cost_level(dispatch.case_cost(cases[2]))),
        ([0, 1], 0),
    ]
    assert client.maps[0][1] > 0
    assert_every_future_recorded(disp, client, told)


def test_a_scheduler_lost_between_levels_leaves_the_rest_lost(stand_in_cost):
    """The first level is handed over (its futures recorded and told of); the scheduler then goes
    away: the other cases are lost, for the watchdog to hand over, and only they."""
    client = MapRecorder(fail_after=1)
    disp, told = make_dispatcher(client, {"s": sweep([0.05, 0.2, 0.1, 0.15, 0.12])})
    state = disp.state.jobs["s"]
    disp.dispatch([("s", state)])
    assert set(state.futures) == {1, 3} == {i for _, i, _ in told}
    assert state.lost == {0, 2, 4} and disp.state.lost.is_set()
    client.fail_after = None  # back: the watchdog's resubmission hands over only the lost cases
    state.lost.clear()
    disp.dispatch([("s", state)])
    assert [([a for _, _, a in calls], p) for calls, p in client.maps[1:]] == [([0.1, 0.12], 5), ([0.05], 1)]
    assert_every_future_recorded(disp, client, told)


def test_no_client_marks_every_case_lost(stand_in_cost):
    disp, told = make_dispatcher(None, {"s": sweep([0.05, 0.2])})
    state = disp.state.jobs["s"]
    disp.dispatch([("s", state)])
    assert state.lost == {0, 1} and not state.futures and not told and disp.state.lost.is_set()
