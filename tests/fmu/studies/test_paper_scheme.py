"""The paper's scheme (docs/paper-scheme.json) keeps its numbers: St, U and the fit of p on six cases of
the quick paper preset equal those recorded (tests/support/paper_scheme_cases.json: first before the
quarter lattice became the default, again at model 0.3.2, whose start changed: tests/support/
paper_scheme.py says by how much), within 1e-9 on the machine type they were recorded on. On
another CPU the free swimmer's coupling, converged to 1e-10 of the speed, turns a last-bit difference
into up to ~1e-9 (tests/support/reference.py): the bound there is 1e-7."""

import json

import pytest
from support.paper_scheme import RECORD, compute
from support.reference import machine

pytestmark = pytest.mark.slow


def test_the_paper_scheme_gives_the_recorded_numbers():
    recorded = json.loads(RECORD.read_text())
    rel = 1e-9 if recorded["machine"] == machine() else 1e-7
    got = compute()
    assert got["periods"] == recorded["periods"]
    for key in ("St", "U"):
        assert got[key] == pytest.approx(recorded[key], rel=rel), key
    assert got["p"] == pytest.approx(recorded["p"], rel=rel)
