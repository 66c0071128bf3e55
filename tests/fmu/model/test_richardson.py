"""``numerics.extrapolation = "richardson"``: the case run at N and 2N elements, its means extrapolated
to N -> inf as 2 X(2N) - X(N) (fmu/model/richardson.py).

The physics test compares with no exact solution (there is none for a free swimmer at A* = 0.2): it
measures the self-convergence of the lattice's St and of the extrapolated St on 20 .. 160 elements,
the route the lattice study chose for the one case whose lattice error is of first order
(docs/BENCHMARKS.md, "Richardson extrapolation in N"). The other tests check that the route is
exactly that extrapolation of two plain runs, and what it says when one of them fails."""

from __future__ import annotations

import cmath
import json
import math

import flexswim.fmu.model.simulation as simulation
import pytest
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import run
from pydantic import ValidationError
from support.physics import observed_order

N = 8


def spec(extrapolation: str = "richardson", panels: int = N, **motion: object) -> Spec:
    numerics = {"panels": panels, "steps_per_period": 16, "tolerance": 1e-2, "extrapolation": extrapolation}
    doc: dict = {"gait": {"amplitude": 0.2}, "drag": {"cp": 0.01}, "numerics": numerics}
    if motion:
        doc["motion"] = motion
    return Spec.model_validate(doc)


def test_the_route_is_the_extrapolation_of_two_plain_runs():
    told: list[tuple[float, str]] = []
    r = run(spec(), progress=lambda f, m: told.append((f, m)), keep_simulation=True)
    coarse, fine = run(spec("none", N)), run(spec("none", 2 * N))
    assert r.converged and coarse.converged and fine.converged and r.failure is None
    for key in ("U", "thrust", "drag", "power", "V_amplitude"):
        assert getattr(r, key) == pytest.approx(2 * getattr(fine, key) - getattr(coarse, key), rel=1e-12)
    # St, Re and the power's coefficients follow from the extrapolated means as in any result.
    f, amplitude = r.spec["gait"]["frequency"], r.A_star * r.spec["body"]["length"]
    assert r.St == pytest.approx(f * amplitude / r.U, rel=1e-12)
    assert r.Re == pytest.approx(r.U * r.spec["body"]["length"] / r.spec["fluid"]["viscosity"], rel=1e-12)
    assert r.Sw == fine.Sw and r.A_star == fine.A_star
    assert r.power_coefficient == pytest.approx(r.power / (0.5 * 1000 * r.U**3 * 1.0), rel=1e-9)
    assert r.spec == spec().model_dump(mode="json")  # the requested spec, not either lattice's
    assert r.periods == coarse.periods + fine.periods
    e = r.extrapolation
    assert e["method"] == "richardson" and e["panels"] == [N, 2 * N] and e["extrapolated"] is True
    assert e["St"] == [coarse.St, fine.St] and e["U"] == [coarse.U, fine.U]
    assert e["St_correction"] == pytest.approx(r.St - fine.St, rel=1e-12)
    assert e["error_estimate"] == pytest.approx(abs(r.St - fine.St) / r.St, rel=1e-12)
    assert r.document()["extrapolation"] == e
    # One monotone progress over both runs, each labelled with its lattice.
    fractions = [x for x, _ in told]
    assert fractions == sorted(fractions) and max(fractions) <= 0.99
    assert told[0][1].startswith(f"{N} elements: ") and told[-1][1].startswith(f"{2 * N} elements: ")
    assert r.simulation is not None and r.simulation.spec.numerics.panels == 2 * N


def test_a_towed_route_extrapolates_the_lateral_force_and_the_moment_harmonic():
    towed = {"type": "towed", "speed": 0.7}
    r = run(spec(**towed))
    coarse, fine = run(spec("none", N, **towed)), run(spec("none", 2 * N, **towed))
    assert r.U == coarse.U == fine.U == 0.7
    for key in ("thrust_coefficient", "lift_coefficient_amplitude"):
        assert getattr(r, key) == pytest.approx(2 * getattr(fine, key) - getattr(coarse, key), rel=1e-12)

    def moment(x):
        return cmath.rect(x.moment_coefficient_amplitude, math.radians(x.moment_coefficient_phase))

    m = 2 * moment(fine) - moment(coarse)
    assert moment(r) == pytest.approx(m, rel=1e-10)


@pytest.mark.parametrize("failing", [N, 2 * N])
def test_a_failure_at_either_lattice_is_the_result_and_nothing_is_extrapolated(monkeypatch, failing):
    step, seen = simulation.Simulation.step, []

    def maybe_fail(sim, dt=None):
        n = sim.spec.numerics.panels
        if sim.steps == 0:
            seen.append(n)
        if n == failing and sim.steps == 20:
            raise simulation.SimulationFailed("coupling did not converge at t = 1 s (step 20)")
        step(sim, dt)

    monkeypatch.setattr(simulation.Simulation, "step", maybe_fail)
    r = run(spec())
    which = "coarser" if failing == N else "finer"
    assert seen == ([N] if failing == N else [N, 2 * N])
    assert not r.converged
    assert r.failure.startswith(
        f"not extrapolated: at {failing} elements (the Richardson route's {which} lattice): "
    )
    assert "coupling did not converge" in r.failure
    assert r.extrapolation == {"method": "richardson", "panels": [N, 2 * N], "extrapolated": False}
    assert r.spec == spec().model_dump(mode="json")


def test_the_schema_bounds_the_route():
    assert Spec.model_validate({"numerics": {"panels": 200, "extrapolation": "richardson"}})
    with pytest.raises(ValidationError, match=r"numerics.panels must be at most 200 .*got 201"):
        Spec.model_validate({"numerics": {"panels": 201, "extrapolation": "richardson"}})
    with pytest.raises(ValidationError, match=r"numerics.method = 'linear' leave it at 'none'"):
        Spec.model_validate({"numerics": {"method": "linear", "extrapolation": "richardson"}})
    with pytest.raises(ValidationError, match="extrapolation"):
        Spec.model_validate({"numerics": {"extrapolation": "aitken"}})


def _order(values: list[float]) -> list[float]:
    """The observed orders of each three successive values."""
    return [observed_order(*values[i : i + 3]) for i in range(len(values) - 2)]


def test_the_extrapolated_st_of_a_large_amplitude_free_swimmer_converges_at_second_order():
    """A* = 0.2, C_P = 0, the default lattice and time step (T/40; at T/80 St moves by 1e-6),
    tolerance 1e-6. Measured (AMD EPYC, 2026-12-24): St = 0.2249005, 0.2247768, 0.2247073, 0.2246711
    at 20, 40, 80, 160 elements, orders 0.83, 0.94 (the lattice's first-order error at large
    amplitude); R(N) = 2 St(2N) - St(N) = 0.2246532, 0.2246378, 0.2246348 at N = 20, 40, 80: order
    2.36."""
    st = []
    for n in (20, 40, 80, 160):
        num = {"panels": n, "tolerance": 1e-6}
        r = run(Spec.model_validate({"gait": {"amplitude": 0.2}, "numerics": num}))
        assert r.converged, r.failure
        st.append(r.St)
    assert all(o < 1.2 for o in _order(st)), st  # first order: the reason for the route
    extrapolated = [2 * b - a for a, b in zip(st[:-1], st[1:], strict=True)]
    (order,) = _order(extrapolated)
    assert order >= 1.8, extrapolated
    # The error estimate the route reports, |R(N) - St(2N)| / R(N), is above R's error (against the
    # finest R) at N = 20 and 40.
    for i in (0, 1):
        estimate = abs(extrapolated[i] - st[i + 1]) / extrapolated[i]
        assert abs(extrapolated[i] / extrapolated[-1] - 1) < estimate


def test_the_cli_prints_the_extrapolation_and_json_holds_it(capsys):
    from flexswim.clients.cli import main

    opts = ["--panels", str(N), "--steps-per-period", "16", "--tolerance", "1e-2", "--cp", "0.01"]
    assert main(["simulate", *opts, "--extrapolation", "richardson", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    e = doc["extrapolation"]
    assert e["panels"] == [N, 2 * N] and doc["spec"]["numerics"]["extrapolation"] == "richardson"
    assert main(["simulate", *opts, "--extrapolation", "richardson"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("extrapolation ")]
    assert lines == [
        f"extrapolation                Richardson from {N} and {2 * N} elements (St {e['St'][0]:.6g}, "
        f"{e['St'][1]:.6g}): correction to St {e['St_correction']:+.3g}, estimated error "
        f"{e['error_estimate']:.2g} of St"
    ]
