"""The model core's numbers on the reference set (tests/support/reference.py) are those recorded in
tests/support/reference_cases.json: within 1e-12 of each series' scale on the machine type it was
recorded on, within OTHER_MACHINE_TOL elsewhere (why: reference.py). A change of the core's code that
moves any path's result by more than round-off fails here."""

import json

import pytest
from support.reference import CASES, OTHER_MACHINE_TOL, REFERENCE_FILE, REL_TOL, compute, machine, mismatches

DOC = json.loads(REFERENCE_FILE.read_text())
REL = REL_TOL if DOC["machine"] == machine() else OTHER_MACHINE_TOL


@pytest.mark.parametrize("name", [n for n in CASES if CASES[n][0] != "fmu"])
def test_reference_case(name):
    bad = mismatches(DOC["cases"][name], compute(name), REL)
    assert not bad, f"{len(bad)} numbers moved beyond {REL:g}, e.g. " + "; ".join(bad[:5])


def test_reference_fmu_step_loop():
    pytest.importorskip("fmpy")
    pytest.importorskip("pythonfmu")
    bad = mismatches(DOC["cases"]["fmu_step_loop"], compute("fmu_step_loop"), REL)
    assert not bad, f"{len(bad)} numbers moved beyond {REL:g}, e.g. " + "; ".join(bad[:5])
