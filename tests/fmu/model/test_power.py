"""The power the body spends on its deformation (the quarter lattice's QuarterFlow.deformation_power)
and the result's power fields (results.CaseResult: power, power_coefficient, cost_of_transport and,
towed, froude_efficiency; docs/MODEL.md, "Power and efficiency").

Exact reference: small-amplitude linear theory (fmu/model/linear.py, an independent spectral
solver; its P satisfies P = U (T_p + S) + E to round-off, test_linear.py). The panel runs are the
towed wave swimmer of test_quarter.py (f = 1 Hz, L = 1 m, U = 2 pi f L / sigma, dt = T/(2N), vortex
core 0.005 L, no far-wake freeze, the 12th period): there the forces converge at second order.
Measured (relative error of the period-mean power, %, 20 / 40 / 80 / 160 elements, A* = 0.001):
  sigma = 5:    +0.630 / +0.180 / +0.0425 / +0.0066   (orders 1.81, 2.08, 2.69)
  sigma = 2 pi: +1.695 / +0.462 / +0.106 / +0.0139    (orders 1.88, 2.12, 2.93)
  sigma = 15:   +1.191 / +0.284 / +0.0681 / +0.0166   (orders 2.07, 2.06, 2.04)
The power before (each element's load times the velocity at its collocation point): at sigma = 2 pi
-61 / -29 / -14 / -7.0 %, first order.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import math

import pytest
from flexswim.clients.cli import main
from flexswim.fmu.model.linear import linear_result
from flexswim.fmu.model.results import CaseResult
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import run
from support.physics import RHO

PERIODS = 12


def towed_wave(sigma: float, amplitude: float, panels: int, **numerics) -> Spec:
    """The towed wave swimmer of test_quarter.py, run for PERIODS periods with no far-wake freeze."""
    num = {"panels": panels, "steps_per_period": 2 * panels, "wake_cutoff": 1000.0, "vortex_core": 0.005}
    num |= {"max_periods": PERIODS, **numerics}
    data = {"gait": {"amplitude": amplitude}, "motion": {"type": "towed", "speed": 2 * math.pi / sigma}}
    return Spec.model_validate({**data, "numerics": num})


@functools.cache
def towed_results(sigma: float, amplitude: float, panels: int) -> tuple[CaseResult, CaseResult]:
    """(panel method, linear theory) for the towed wave. The panel run stops at max_periods (its wake
    never reaches the cutoff, so it is never judged steady); its means are over the last period."""
    spec = towed_wave(sigma, amplitude, panels)
    panel = run(spec, keep_simulation=True)
    assert panel.periods == PERIODS and panel.averaged_periods == 1, panel
    linear = linear_result(towed_wave(sigma, amplitude, panels, method="linear"))
    return panel, linear


def power_error(sigma: float, amplitude: float, panels: int) -> float:
    panel, linear = towed_results(sigma, amplitude, panels)
    assert panel.power_coefficient is not None and linear.power_coefficient is not None
    return panel.power_coefficient / linear.power_coefficient - 1


def test_towed_waving_plate_power_coefficient_is_linear_theory_within_the_lattice_accuracy():
    """Acceptance (issue 25): the towed waving plate at A* = 0.005, sigma = 15 (towed slower than its
    wave, so the body spends power, P > 0), against linear theory's power coefficient.

    The bound is the lattice's accuracy: twice the lattice error measured at A* = 0.001 with the
    same numerics (+1.19 % at 20 elements, +0.28 % at 40; module docstring), which leaves room for
    the finite amplitude's share (measured: the A* = 0.005 errors are +1.146 % and +0.346 %, within
    0.07 % of those at A* = 0.001). Measured ratio e_20 / e_40 = 3.3 (first order would give 2)."""
    e20, e40 = power_error(15.0, 0.005, 20), power_error(15.0, 0.005, 40)
    assert abs(e20) < 2 * 0.0119 and abs(e40) < 2 * 0.0028, (e20, e40)
    assert abs(e20 / e40) > 3.0, (e20, e40)
    panel, linear = towed_results(15.0, 0.005, 40)
    assert panel.power is not None and linear.power is not None and linear.power > 0
    assert panel.power == pytest.approx(linear.power, rel=2 * 0.0028)
    # The Froude efficiency U T / P: T (pressure thrust, +0.31 % at 40) and P err alike; measured
    # -0.24 % at 20, -0.034 % at 40.
    assert panel.froude_efficiency == pytest.approx(linear.froude_efficiency, rel=0.002)
    assert panel.cost_of_transport == pytest.approx(linear.cost_of_transport, rel=2 * 0.0028)


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [5.0, 2 * math.pi, 15.0])
def test_the_power_converges_at_second_order(sigma):
    """A* = 0.001 (the linear limit: the finite amplitude's share is below the finest lattice's
    error), 20 / 40 / 80 elements (module docstring): order >= 1.8 on the finest pair, within 0.6 %
    at 40 (measured <= 0.46 %). Energy balance: P - U (T_p + S), T_p and S the panel method's
    pressure thrust and suction, is linear theory's wake energy flux E within 0.1 % of P at 80
    elements (measured <= 0.06 %)."""
    errors = {n: power_error(sigma, 0.001, n) for n in (20, 40, 80)}
    order = math.log2(abs(errors[40] / errors[80]))
    assert order >= 1.8 and abs(errors[40]) < 0.006, (errors, order)
    assert abs(errors[20]) > abs(errors[40]) > abs(errors[80]), errors
    panel, linear = towed_results(sigma, 0.001, 80)
    sim = panel.simulation
    n = sim.spec.numerics.steps_per_period
    r = sim.records()
    thrust_p, suction = r["pressure_x"][-n:].mean(), r["suction_x"][-n:].mean()
    U = sim.spec.motion.speed
    assert panel.power is not None and linear.power is not None
    balance = panel.power - U * (thrust_p + suction) - linear.model_extra["wake_energy_flux"]
    assert abs(balance) < 1e-3 * abs(linear.power), (balance, linear.power)


def test_the_linear_method_gives_the_power_fields_of_their_definitions():
    """numerics.method = "linear": power is linear theory's P; power_coefficient = P / (0.5 rho U^3 L),
    cost_of_transport = P / (M U), froude_efficiency = U T / P (T the result's thrust: the pressure
    thrust without suction); a towed swimmer faster than its wave (sigma = 5) takes power from the
    flow (P < 0): no Froude efficiency; a free swimmer has none either."""
    towed = linear_result(towed_wave(15.0, 0.05, 20, method="linear"))
    U, L, M = towed.U, 1.0, towed_wave(15.0, 0.05, 20).body.mass
    assert U is not None and towed.power is not None and towed.thrust is not None and towed.power > 0
    x = towed.model_extra
    assert towed.power == pytest.approx(
        U * (x["thrust_pressure"] + x["suction"]) + x["wake_energy_flux"], rel=1e-9
    )
    assert towed.power_coefficient == pytest.approx(towed.power / (0.5 * RHO * U**3 * L), rel=1e-14)
    assert towed.cost_of_transport == pytest.approx(towed.power / (M * U), rel=1e-14)
    assert towed.thrust == x["thrust_pressure"]
    assert towed.froude_efficiency == pytest.approx(U * towed.thrust / towed.power, rel=1e-14)
    assert 0 < towed.froude_efficiency < 1
    fast = linear_result(towed_wave(5.0, 0.05, 20, method="linear"))
    assert fast.power is not None and fast.power < 0 and fast.froude_efficiency is None
    assert "froude_efficiency" in fast.document()
    free = linear_result(Spec.model_validate({"drag": {"cp": 0.01}, "numerics": {"method": "linear"}}))
    assert free.U is not None and free.power is not None and free.power > 0
    assert free.cost_of_transport == pytest.approx(
        free.power / (free.spec["body"]["mass"] * free.U), rel=1e-14
    )
    assert "froude_efficiency" not in free.document()


def test_a_free_swimmer_at_rest_spends_no_power():
    """Zero amplitude (answered at once, steady._at_rest): power 0; the coefficients need U > 0."""
    r = run(Spec.model_validate({"gait": {"amplitude": 0.0}}))
    assert r.power == 0.0 and r.power_coefficient is None and r.cost_of_transport is None
    assert {"power", "power_coefficient", "cost_of_transport"} <= set(r.document())


def _simulate_json(*argv: str) -> dict:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["simulate", "--json", *argv])
    assert rc in (0, 1), err.getvalue()  # 1: not steady in so few periods, still a result
    return json.loads(out.getvalue())


def test_the_result_and_the_cli_json_carry_the_power_fields():
    """A short panel run (towed and free) through `flexswim simulate --json`: the document has the
    power fields, consistent with their definitions; the power is the period mean of the recorded
    power over the averaged periods (as thrust and drag)."""
    coarse = ["--panels", "10", "--steps-per-period", "16", "--max-periods", "3"]
    towed = _simulate_json(*coarse, "--towed-speed", "0.5", "--amplitude", "0.05")
    free = _simulate_json(*coarse, "--cp", "0.01")
    for doc in (towed, free):
        assert {"power", "power_coefficient", "cost_of_transport"} <= set(doc), doc
        U, L, M = doc["U"], doc["spec"]["body"]["length"], doc["spec"]["body"]["mass"]
        assert doc["power_coefficient"] == pytest.approx(doc["power"] / (0.5 * RHO * U**3 * L), rel=1e-12)
        assert doc["cost_of_transport"] == pytest.approx(doc["power"] / (M * U), rel=1e-12)
    assert towed["power"] > 0
    assert towed["froude_efficiency"] == pytest.approx(0.5 * towed["thrust"] / towed["power"], rel=1e-12)
    assert "froude_efficiency" not in free
    spec = Spec.model_validate({**towed["spec"], "numerics": {**towed["spec"]["numerics"], "max_periods": 3}})
    r = run(spec, keep_simulation=True)
    n, k = spec.numerics.steps_per_period, r.averaged_periods
    assert k is not None and r.power == pytest.approx(
        r.simulation.record("power")[-k * n :].mean(), rel=1e-12
    )
    assert r.power == pytest.approx(towed["power"], rel=1e-12)


@pytest.mark.slow
def test_a_free_swimmers_power_converges_at_second_order():
    """Free swimmer, default gait and mass (its recoil included), no drag, A* = 0.0025, dt = T/(2N),
    tolerance 1e-5, against linear theory at its own self-propelled speed: order >= 1.8 on the
    finest pair, within 0.5 % at 40 elements. Measured +0.907 / +0.220 / +0.037 % at 20 / 40 / 80
    (orders 2.04, 2.57); St within 1.3e-5 of linear theory's throughout."""
    linear = linear_result(
        Spec.model_validate({"gait": {"amplitude": 0.0025}, "numerics": {"method": "linear"}})
    )
    errors = {}
    for n in (20, 40, 80):
        num = {"panels": n, "steps_per_period": 2 * n, "tolerance": 1e-5}
        r = run(Spec.model_validate({"gait": {"amplitude": 0.0025}, "numerics": num}))
        assert r.converged and r.power is not None and linear.power is not None, r.failure
        errors[n] = r.power / linear.power - 1
    order = math.log2(abs(errors[40] / errors[80]))
    assert order >= 1.8 and abs(errors[40]) < 0.005, (errors, order)
