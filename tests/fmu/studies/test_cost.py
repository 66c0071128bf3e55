"""A sweep runs its costliest cases first (fmu/studies/cost.py), so that one slow case does not finish
the sweep alone."""

from __future__ import annotations

import json

import distributed
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.studies import cost, sweep


def test_the_estimate_ranks_the_slow_swimmers_first():
    """The paper's slowest case (A* = 0.02, C_P = 0.1: its wake takes about 160 periods to reach the
    cutoff) above a fast swimmer (A* = 0.2, C_P = 0) and more elements above fewer; linear theory free."""
    slow = Spec.model_validate({"gait": {"amplitude": 0.02}, "drag": {"cp": 0.1}})
    fast = Spec.model_validate({"gait": {"amplitude": 0.2}})
    fine = Spec.model_validate({"gait": {"amplitude": 0.2}, "numerics": {"panels": 80}})
    linear = Spec.model_validate({"numerics": {"method": "linear"}})
    assert cost.estimated_cost(slow) > cost.estimated_cost(fine) > cost.estimated_cost(fast) > 0
    assert cost.estimated_cost(linear) == 0.0
    # The Richardson route runs the case at panels and at 2 x panels: the sum of the two.
    route = Spec.model_validate(
        {"gait": {"amplitude": 0.2}, "numerics": {"panels": 40, "extrapolation": "richardson"}}
    )
    at_40 = Spec.model_validate({"gait": {"amplitude": 0.2}, "numerics": {"panels": 40}})
    assert cost.estimated_cost(route) == cost.estimated_cost(at_40) + cost.estimated_cost(fine)


def test_a_sweeps_cases_are_dispatched_longest_first(tmp_path, monkeypatch):
    """With a stand-in cost (the amplitude), run_sweep submits the cases costliest first, at
    descending priorities, and still returns them in the sweep's order."""
    monkeypatch.setattr(cost, "estimated_cost", lambda spec: spec.gait.amplitude)

    class Future:
        def __init__(self, doc):
            self.doc = doc

        def result(self):
            return self.doc

    class Client:
        def __init__(self):
            self.submitted: list[tuple[float, int]] = []

        def submit(self, fn, spec_json, key, pure, priority):
            self.submitted.append((json.loads(spec_json)["gait"]["amplitude"], priority))
            return Future(fn(spec_json))

        def close(self):
            pass

    client = Client()
    monkeypatch.setattr(sweep, "dask_client", lambda *args, **kwargs: (client, None))
    monkeypatch.setattr(distributed, "as_completed", lambda futures: list(futures))
    amplitudes = [0.05, 0.2, 0.1, 0.15]
    cases = [
        (None, Spec.model_validate({"gait": {"amplitude": a}, "numerics": {"method": "linear"}}))
        for a in amplitudes
    ]
    doc = sweep.run_sweep(cases, tmp_path / "cache")
    assert [a for a, _ in client.submitted] == [0.2, 0.15, 0.1, 0.05]
    priorities = [p for _, p in client.submitted]
    assert priorities == sorted(priorities, reverse=True) and len(set(priorities)) == 4
    assert [c["A_star"] for c in doc["cases"]] == amplitudes
