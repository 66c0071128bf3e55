"""The Python client's sweep bodies, checked against the service's own job models (no server)."""

from __future__ import annotations

import pytest
from flexswim.clients.client import sweep_body
from flexswim.service.models import job_key, normalise_body


def test_a_grid_sweep_is_the_job_of_its_cases():
    # The service expands a grid to every combination (first key slowest): the same job as the
    # equivalent list of cases, so both bodies have one key (the second submission deduplicates).
    base = {"drag": {"cp": 0.01}, "numerics": {"panels": 10}}
    grid = sweep_body(
        None, None, False, grid={"gait.amplitude": [0.1, 0.2], "drag.cp": [0.01, 0.02]}, base=base
    )
    assert grid == {
        "kind": "sweep",
        "base": base,
        "grid": {"gait.amplitude": [0.1, 0.2], "drag.cp": [0.01, 0.02]},
    }
    cases = [
        {"gait": {"amplitude": a}, "drag": {"cp": cp}, "numerics": {"panels": 10}}
        for a in (0.1, 0.2)
        for cp in (0.01, 0.02)
    ]
    as_cases = sweep_body(None, cases, False)
    assert job_key(normalise_body(grid)) == job_key(normalise_body(as_cases))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (dict(preset="paper", cases=[{}]), "exactly one of preset, cases and grid"),
        (dict(), "exactly one of preset, cases and grid"),
        (dict(cases=[{}], base={}), "base applies to a grid only"),
        (dict(grid={"gait.amplitude": [0.1]}, quick=True), "quick applies to a preset only"),
    ],
)
def test_a_sweep_body_that_is_not_one_form_is_refused(args, message):
    kw = dict(preset=None, cases=None, quick=False) | args
    with pytest.raises(ValueError, match=message):
        sweep_body(kw.pop("preset"), kw.pop("cases"), kw.pop("quick"), **kw)
