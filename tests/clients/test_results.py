"""The client's typed results are the project's one result model, and the CLI's table follows it
(no server, no simulation: hand-made result documents and a fit of exact synthetic data)."""

from __future__ import annotations

import pytest
from flexswim.clients import client
from flexswim.clients.cli import local
from flexswim.fmu.model import results as model_results
from flexswim.fmu.studies import fits
from flexswim.fmu.studies import results as study_results

P = 1.1  # the slope of the synthetic vortex-drag cases, St = P A* exactly


def _case(a_star: float, **extra) -> dict:
    return {
        "St": P * a_star,
        "A_star": a_star,
        "Re": 1e4,
        "Sw": 1e5,
        "U": 0.5,
        "converged": True,
        "spec": {"drag": {"cp": 0.0, "alpha": 0.0}},
        "study": "vortex-drag",
        **extra,
    }


def test_the_client_types_are_the_model_types():
    assert client.CaseResult is model_results.CaseResult
    assert client.FitValue is study_results.FitValue
    assert issubclass(client.SweepResult, study_results.SweepResult)
    # The client's SweepResult adds a method, no field of its own.
    assert client.SweepResult.model_fields.keys() == study_results.SweepResult.model_fields.keys()


def test_job_simulation_is_a_case_result_with_the_extras_kept():
    doc = _case(0.05, worker="tcp://127.0.0.1:1234", wall_time=0.5)
    job = client.Job.from_dict({"id": "a", "kind": "simulation", "status": "succeeded", "result": doc})
    sim = job.simulation
    assert isinstance(sim, model_results.CaseResult) and sim.St == pytest.approx(P * 0.05)
    assert sim.wall_time == 0.5 and sim.model_extra == {"worker": "tcp://127.0.0.1:1234"}
    with pytest.raises(ValueError, match="no sweep result"):
        _ = job.sweep


def test_sweep_constant_of_a_fit_of_exact_data():
    # St = P A* exactly on the small-amplitude cases: the least-squares slope through the origin is P.
    amplitudes = (0.01, 0.02, 0.04, 0.08)
    cases = [_case(a) for a in amplitudes]
    doc = {"cases": cases, "fit": fits.fit_cases(cases), "provenance": {"computed": 4}}
    job = client.Job.from_dict({"id": "b", "kind": "sweep", "status": "succeeded", "result": doc})
    sweep = job.sweep
    assert isinstance(sweep, client.SweepResult) and [c.converged for c in sweep.cases] == [True] * 4
    p = sweep.constant("p")
    assert isinstance(p, study_results.FitValue) and p.n == len(amplitudes)
    assert p.value == pytest.approx(P, rel=1e-12) and p.value == doc["fit"]["p"]["value"]
    assert p.range["A_star"] == [min(amplitudes), max(amplitudes)]
    for absent in ("k0", "k3", "no-such-constant", "n_cases", "notes", "re_sw_exponent"):
        assert sweep.constant(absent) is None, absent
    with pytest.raises(ValueError, match="no simulation result"):
        _ = job.simulation


def test_sweep_constant_reads_a_quantity_the_fit_adds_beyond_the_named_ones():
    fit = {"pressure_prediction_error": {"max": 0.02, "mean": 0.01, "n": 5}}
    p = client.SweepResult.model_validate({"cases": [], "fit": fit}).constant("pressure_prediction_error")
    assert isinstance(p, study_results.FitValue) and p.value is None and p.n == 5
    assert p.model_extra == {"max": 0.02, "mean": 0.01}


def test_the_cli_table_rows_are_the_model_contract_fields(capsys):
    towed = _case(0.05, thrust=-0.1, drag=0.0, thrust_coefficient=-0.8, lift_coefficient_amplitude=0.3)
    towed |= {"power": 0.2, "power_coefficient": 3.2, "cost_of_transport": 0.004, "froude_efficiency": None}
    towed |= {"moment_coefficient_amplitude": 0.01, "moment_coefficient_phase": -15.0}
    towed |= {"Sw": 2e5, "periods": 8, "residual": 1e-3, "version": "x", "failure": "not steady"}
    local.print_table(towed)
    rows = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    contract = [f for f in (*model_results.RESULT_FIELDS, *model_results.TOWED_FIELDS) if f != "spec"]
    assert rows == [*contract, "failure"]
    assert set(rows) <= set(model_results.CaseResult.model_fields)
    local.print_table(towed | {"failure": None})  # no failure row for a run without one
    assert "failure" not in capsys.readouterr().out
