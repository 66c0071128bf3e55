"""Self-propelled swimming to steady state (docs/MODEL.md, sections 4 and 5)."""

import math

import flexswim.fmu.model.simulation as simulation
import numpy as np
import pytest
from flexswim.fmu.model.linear import linear_result
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import run
from flexswim.fmu.model.theory import added_mass_normal


def free(amplitude=0.2, cp=0.0, alpha=0.0, length=1.0, mass=100.0, frequency=1.0, **numerics):
    return Spec.model_validate(
        {
            "gait": {"amplitude": amplitude * length, "frequency": frequency},
            "body": {"length": length, "mass": mass},
            "drag": {"cp": cp, "alpha": alpha},
            "numerics": {"max_periods": 400, **numerics},
        }
    )


@pytest.mark.slow
def test_stable_at_small_mass_ratios_and_the_recoil_follows_the_added_mass():
    """M/(rho L^2) = 0.1 (the paper's turbulent runs), 0.0125 (its laminar runs) and 0.01 reach a
    steady state without blow-up (the lateral added mass is about 8 M at 0.1: an explicit coupling
    would not be stable). Yaw is fixed, so the lateral recoil of the centre of mass scales as
    1/(M + m_a), m_a = rho pi L^2/4 the plate's added mass: the ratio of recoil amplitudes reproduces
    (m_a + M1)/(m_a + M2) within 3 %. The L = 0.08 m, M = 0.08 kg/m set-up is L = 1 m, M = 12.5
    kg/m scaled: the same St to 1e-9."""
    heavy = run(free(cp=0.01, mass=100.0))
    light = run(free(cp=0.01, length=0.08, mass=0.08))
    lightest = run(free(cp=0.01, mass=10.0))
    for r in (heavy, light, lightest):
        assert r.converged, r.failure
        assert math.isfinite(r.St) and 0.05 < r.St < 1.0
    scaled = run(free(cp=0.01, mass=12.5))
    assert scaled.St == pytest.approx(light.St, rel=1e-9)
    m_a = added_mass_normal(1.0, 1000.0)
    predicted = (m_a + 100.0) / (m_a + 12.5)
    assert scaled.V_amplitude / heavy.V_amplitude == pytest.approx(predicted, rel=0.03)


@pytest.mark.slow
@pytest.mark.parametrize(("a_star", "cp"), [(0.05, 0.0), (0.2, 0.01)])
def test_steady_speed_depends_on_the_mass_ratio_only_through_the_recoil(a_star, cp):
    """St at M/(rho L^2) = 0.1, 0.0125 and 0.01 (default numerics, Newton on the centre of mass).

    With yaw fixed, the centre of mass recoils laterally with an amplitude ~ 1/(M + m_a), so St keeps
    a small dependence on M while M/(rho L^2) << 1: exact small-amplitude theory (linear.py, an
    independent solver) puts it at 1.66 % (A* -> 0, C_P = 0) and 1.77 % (C_P = 0.01) between 0.1 and
    0.01. Measured here: 1.6 % at A* = 0.05, C_P = 0 and 2.4 % at A* = 0.2, C_P = 0.01 (finite
    amplitude adds 0.7 %; 2.5 % at 40 panels, so not a discretisation error). Asserted: the limit
    M -> 0 is reached (0.0125 and 0.01 within 0.2 %), and the change from 0.1 to 0.01 is the linear
    theory's within 1 percentage point (a run-to-run spread of 1e-4 leaves a 10x margin)."""
    sts = {}
    for ratio in (0.1, 0.0125, 0.01):
        r = run(free(amplitude=a_star, cp=cp, mass=1000.0 * ratio, max_periods=500))
        assert r.converged, r.failure
        sts[ratio] = r.St
    assert sts[0.0125] == pytest.approx(sts[0.01], rel=2e-3)
    linear = {
        ratio: linear_result(free(amplitude=a_star, cp=cp, mass=1000.0 * ratio, method="linear")).St
        for ratio in (0.1, 0.01)
    }
    change, predicted = sts[0.1] / sts[0.01] - 1, linear[0.1] / linear[0.01] - 1
    assert 0.0 < predicted < 0.02 and abs(change - predicted) < 0.01, (change, predicted)


@pytest.mark.slow
@pytest.mark.parametrize("a_star", [0.05, 0.2])
@pytest.mark.parametrize("cp", [0.0, 0.01])
def test_cold_and_accelerated_starts_agree(a_star, cp):
    spec = free(amplitude=a_star, cp=cp)
    fast, cold = run(spec, accelerate=True), run(spec, accelerate=False)
    assert fast.converged and cold.converged
    assert fast.St == pytest.approx(cold.St, rel=0.005)


@pytest.mark.slow
def test_without_drag_st_does_not_depend_on_viscosity_and_st_over_a_is_constant():
    """C_P = C_F = 0: nothing viscous is left, so St is the same to round-off for any Sw; and
    St/A* tends to a constant p as A* -> 0 (A* = 0.01, 0.02, 0.05; M/(rho L^2) = 0.01 keeps the
    approach short)."""
    a = run(free(amplitude=0.05, mass=10.0))
    viscous = free(amplitude=0.05, mass=10.0).model_dump()
    viscous["fluid"]["viscosity"] = 1e-4
    b = run(Spec.model_validate(viscous))
    assert b.Sw == pytest.approx(a.Sw / 100)
    assert b.St == a.St
    ratios = [run(free(amplitude=s, mass=10.0)).St / s for s in (0.01, 0.02)] + [a.St / 0.05]
    assert max(ratios) - min(ratios) < 0.01 * ratios[0], ratios
    assert abs(ratios[0] - ratios[1]) < 0.005 * ratios[0], ratios


@pytest.mark.slow
def test_pressure_drag_balance_tends_to_st_squared_proportional_to_cp():
    """At large C_P, thrust ~ St^2 balances drag ~ C_P: d ln St / d ln C_P rises towards 1/2."""
    cps = [0.01, 0.04, 0.16, 0.64]
    st = [run(free(cp=c)).St for c in cps]
    slopes = np.diff(np.log(st)) / np.diff(np.log(cps))
    assert np.all(np.diff(slopes) > 0), slopes
    assert 0.4 < slopes[-1] <= 0.55, slopes


@pytest.mark.slow
def test_skin_friction_weighs_more_at_low_reynolds_number():
    """alpha = 4, C_P = 0 (laminar setup, L = 0.08 m): St grows as Sw falls (frequency lowered)."""
    sts = [run(free(alpha=4.0, length=0.08, mass=0.08, frequency=f)).St for f in (4.0, 1.0, 0.25)]
    assert sts[0] < sts[1] < sts[2], sts


def test_failures_are_results_not_exceptions(monkeypatch):
    short = run(free(max_periods=2))
    assert short.converged is False and "not steady after 2 periods" in short.failure

    def broken(sim, U):
        return float("nan"), 0.0

    monkeypatch.setattr(simulation.Simulation, "parasitic_drag", broken)
    r = run(free(cp=0.01))
    assert r.converged is False
    assert "non-finite" in r.failure or "did not converge" in r.failure


@pytest.mark.parametrize(
    "gait",
    [{"amplitude": 0.0}, {"type": "heave_pitch", "heave": 0.0, "pitch": 0.0}],
    ids=["wave", "plate"],
)
def test_zero_amplitude_is_answered_at_once(gait, monkeypatch):
    """A free swimmer whose gait moves no point of the body makes no thrust: from rest it stays at
    rest, whatever its drag. That is the answer, U = 0, without a run (it used to run 500 periods,
    177 s, and fail "not steady"). Given a speed to start from, it is simulated as before."""

    def no_simulation(*args, **kwargs):
        raise AssertionError("a Simulation was made")

    monkeypatch.setattr(simulation, "Simulation", no_simulation)
    r = run(Spec.model_validate({"gait": gait, "drag": {"cp": 0.01}}))
    assert r.converged and r.failure is None and r.periods == 0
    assert r.U == 0.0 and r.thrust == 0.0 and r.drag == 0.0 and r.St is None
    assert "stays at rest" in r.note and "nothing was simulated" in r.note
    with pytest.raises(AssertionError, match="a Simulation was made"):
        run(Spec.model_validate({"gait": gait, "drag": {"cp": 0.01}}), initial_speed=0.5)
