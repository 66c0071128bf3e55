"""The hydrodynamic moment (Simulation.hydrodynamic_moment, the ``moment`` record; the towed results'
moment_coefficient_amplitude and moment_coefficient_phase) against exact theory.

Exact references: Theodorsen's moment about the pivot (theory.theodorsen_moment) for the towed heaving
plate, which small-amplitude linear theory (linear.py, an independent spectral solver, its moment
shifted from mid-chord to the pivot) reproduces to round-off; linear theory for the towed wave
swimmer. The plate pivots at its leading edge (pivot 0): about the quarter chord the circulatory
lift of pure heave has no moment and only the added mass would be checked.

Measured (towed plate, U = 1 m/s, chord 1 m, h0/b = 0.005, dt = T/(2N), last of 16 periods; relative
error of the first harmonic's amplitude, phase error in degrees; 20 / 40 / 80 / 160 elements):
    k = 0.5: amplitude -4.3e-4 / -4.4e-5 / -1.8e-6 / +1.9e-6, phase +0.060 / -0.0033 / -0.0019 / -0.0006
    k = 1:   amplitude -7.6e-4 / -2.3e-4 / -5.4e-5 / -7.1e-6, phase +0.014 / -0.0057 / -0.0025 / -0.0012
    k = 2:   amplitude -1.7e-3 / -4.4e-4 / -1.0e-4 / -9.8e-6, phase +0.043 / +0.0057 / -0.00002 / -0.0031
Amplitude orders (20 -> 40, 40 -> 80): 3.3, 4.6 (k = 0.5), 1.71, 2.11 (k = 1), 1.93, 2.08 (k = 2). The
phase errors are milli-degrees and converge more slowly; the lift's phase does the same (k = 1:
+0.0047 / -0.0024 / -0.0011 / -0.00065 deg), so it is the lattice's force, not the moment's lever
arms; part of it (about -7e-4 deg for the moment at k = 1) is the finite amplitude's, measured by
halving h0 (neither the time step, the vortex core nor the run's length moves it by more than 2e-4
deg). The node lattice (each panel's load at its midpoint): +5.6 / +3.2 / +1.9 % at k = 1, first order.
"""

from __future__ import annotations

import functools
import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest
from flexswim.fmu.model.linear import linear_result
from flexswim.fmu.model.results import TOWED_FIELDS
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import summarise
from flexswim.fmu.model.theory import theodorsen_moment
from support.physics import RHO, harmonic, plate_spec, run_periods

H0 = 0.0025  # heave amplitude (m) of the unit-chord plate: h0/b = 0.005, the linear limit
PIVOT = 0.0  # the leading edge


def phase_error(got: complex, exact: complex) -> float:
    """The phase of got relative to exact, degrees."""
    r = got / exact
    return math.degrees(math.atan2(r.imag, r.real))


@functools.cache
def plate_errors(k: float, panels: int, lattice: str = "quarter") -> tuple[float, float]:
    """Heaving plate (module docstring): the moment's relative amplitude error and phase error
    (degrees) against Theodorsen over the last of 16 periods."""
    spec = plate_spec(k, heave=H0, pivot=PIVOT, panels=panels, spp=2 * panels, lattice=lattice)
    got = harmonic(run_periods(spec, 16), "moment")
    exact = theodorsen_moment(k, 1.0, 1.0, RHO, H0, 0.0, PIVOT)
    return abs(got) / abs(exact) - 1.0, phase_error(got, exact)


def test_the_heaving_plate_moment_matches_theodorsen_in_the_towed_result():
    """k = 1, 20 elements, through steady.summarise (the result's fields): within twice the measured
    error (-0.076 %, +0.014 deg), the reference Theodorsen's moment about the leading edge on
    0.5 rho U^2 L^2."""
    k = 1.0
    spec = plate_spec(k, heave=H0, pivot=PIVOT, panels=20, spp=40)
    sim = run_periods(spec, 16)
    doc = summarise(sim, 16, 0.0, True, None, time.perf_counter()).document()
    exact = theodorsen_moment(k, 1.0, 1.0, RHO, H0, 0.0, PIVOT)
    amplitude = abs(exact) / (0.5 * RHO)
    assert doc["moment_coefficient_amplitude"] == pytest.approx(amplitude, rel=1.5e-3)
    assert doc["moment_coefficient_phase"] == pytest.approx(math.degrees(np.angle(exact)), abs=0.03)
    # and the record's harmonic is the field's
    X = harmonic(sim, "moment")
    assert doc["moment_coefficient_amplitude"] == pytest.approx(abs(X) / (0.5 * RHO), rel=1e-12)


def test_the_moment_error_falls_from_20_to_40_elements_and_the_node_lattice_is_first_order():
    """k = 1: the quarter lattice's amplitude error falls by at least 3 from 20 to 40 elements
    (measured 3.3: -0.076 % to -0.023 %), its phase error stays below 0.03 deg; the node lattice's
    is 5.6 % and 3.2 % (measured), falling by less than 2 (first order)."""
    e20, e40 = plate_errors(1.0, 20), plate_errors(1.0, 40)
    assert abs(e20[0]) / abs(e40[0]) > 3.0 and abs(e40[0]) < 5e-4, (e20, e40)
    assert abs(e20[1]) < 0.03 and abs(e40[1]) < 0.03, (e20, e40)
    n20, n40 = plate_errors(1.0, 20, "node"), plate_errors(1.0, 40, "node")
    assert 0.04 < n20[0] < 0.07 and 0.025 < n40[0] < 0.04 and n20[0] / n40[0] < 2.0, (n20, n40)


@pytest.mark.slow
@pytest.mark.parametrize("k", [0.5, 1.0, 2.0])
def test_the_heaving_plate_moment_converges_at_second_order(k):
    """20, 40 and 80 elements (module docstring): the amplitude's observed order 40 -> 80 is at least
    1.8 (measured 4.6, 2.11, 2.08) and its error at 80 below 2e-4 (measured 1.8e-6, 5.4e-5, 1.0e-4);
    the phase error below 0.1 deg at 20 and 0.01 deg at 40 and 80 (measured at most 0.060 and 0.0057)."""
    e = {n: plate_errors(k, n) for n in (20, 40, 80)}
    amp = {n: abs(v[0]) for n, v in e.items()}
    assert math.log2(amp[40] / amp[80]) >= 1.8 and amp[80] < 2e-4, e
    assert amp[20] > amp[40] > amp[80], e
    assert abs(e[20][1]) < 0.1 and abs(e[40][1]) < 0.01 and abs(e[80][1]) < 0.01, e


def plate_doc(heave: float, pitch: float, phase: float, pivot: float, k: float) -> dict:
    gait = dict(type="heave_pitch", heave=heave, pitch=pitch, phase=phase, pivot=pivot, frequency=k / math.pi)
    return dict(gait=gait, body=dict(length=1.0), motion=dict(type="towed", speed=1.0))


@pytest.mark.parametrize(
    "heave, pitch, phase, pivot, k",
    [
        (0.0025, 0.0, 90.0, 0.0, 1.0),
        (0.01, 0.0, 0.0, 0.5, 0.5),
        (0.0, 3.0, 0.0, 0.3, 2.0),
        (0.02, 4.0, 45.0, 0.7, 1.5),
    ],
)
def test_the_linear_methods_moment_fields_are_theodorsens(heave, pitch, phase, pivot, k):
    """method = "linear": the moment about the pivot from linear theory's mid-chord moment and lateral
    force equals Theodorsen's for heave and pitch at any pivot (measured: 3e-14 relative)."""
    doc = plate_doc(heave, pitch, phase, pivot, k)
    r = linear_result(Spec.model_validate({**doc, "numerics": {"method": "linear"}}))
    p = math.radians(pitch) * complex(math.cos(math.radians(phase)), math.sin(math.radians(phase)))
    exact = theodorsen_moment(k, 1.0, 1.0, RHO, heave, p, pivot)
    assert r.moment_coefficient_amplitude == pytest.approx(abs(exact) / (0.5 * RHO), rel=1e-12)
    assert r.moment_coefficient_phase == pytest.approx(math.degrees(np.angle(exact)), abs=1e-10)


def test_the_towed_wave_moment_matches_linear_theory():
    """Towed wave swimmer, A* = 0.001, sigma = 2 pi, 20 elements, dt = T/40, core 0.005 L, last of 12
    periods, about its centre of mass: within twice the measured error (amplitude -0.040 %, phase
    +0.063 deg; at 40 and 80 elements -0.013 / +0.0016 % and +0.023 / +0.0075 deg) of linear
    theory's moment about mid-chord (the centroid sits at s = L/2 to first order)."""
    num = {"panels": 20, "steps_per_period": 40, "vortex_core": 0.005, "wake_cutoff": 1000.0}
    doc = {"gait": {"amplitude": 0.001}, "motion": {"type": "towed", "speed": 1.0}}
    spec = Spec.model_validate({**doc, "numerics": num})
    sim = run_periods(spec, 12)
    got = summarise(sim, 12, 0.0, True, None, time.perf_counter())
    lin = linear_result(Spec.model_validate({**doc, "numerics": {"method": "linear"}}))
    assert got.moment_coefficient_amplitude == pytest.approx(lin.moment_coefficient_amplitude, rel=8e-4)
    assert got.moment_coefficient_phase == pytest.approx(lin.moment_coefficient_phase, abs=0.13)


def test_the_moment_about_another_point_shifts_by_the_pressure_force():
    """M_b = M_a + (a - b) x F, F the pressure force, to round-off, on a curved towed swimmer: every
    part of the lattice's load (the junction's included) is where the force's parts are."""
    spec = Spec.model_validate(
        {"gait": {"amplitude": 0.1}, "motion": {"type": "towed", "speed": 0.7}, "numerics": {"panels": 16}}
    )
    sim = run_periods(spec, 1)
    sol, flow = sim.solution, sim.flow
    a, b = np.array([0.1, -0.05]), np.array([-0.7, 0.3])
    F = sol.force_pressure
    shifted = flow.pressure_moment(sol, a) + (a - b)[0] * F[1] - (a - b)[1] * F[0]
    scale = float(np.abs(F).max())  # N/m times the 1 m body
    assert abs(flow.pressure_moment(sol, b) - shifted) <= 1e-12 * scale
    assert abs(flow.pressure_moment(sol, a)) > 1e-3 * scale  # not a trivial zero


def test_the_cli_json_carries_the_moment_fields():
    """`flexswim simulate --gait heave_pitch --towed-speed 1 --method linear --json`: the towed fields,
    the moment's as linear_result gives them."""
    args = ["--gait", "heave_pitch", "--heave", "0.01", "--pivot", "0.5", "--towed-speed", "1"]
    p = subprocess.run(
        [sys.executable, "-m", "flexswim.clients.cli", "simulate", *args, "--method", "linear", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    for key in TOWED_FIELDS:
        assert key in doc, key
    r = linear_result(Spec.model_validate(doc["spec"]))
    assert doc["moment_coefficient_amplitude"] == pytest.approx(r.moment_coefficient_amplitude, rel=1e-12)
    assert doc["moment_coefficient_phase"] == pytest.approx(r.moment_coefficient_phase, rel=1e-12)
    assert doc["moment_coefficient_amplitude"] > 0
