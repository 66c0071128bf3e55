"""The time-stepping panel method converges to exact small-amplitude theory (fmu/model/linear.py, an
independent solver: linearised potential flow over the waving plate, Chebyshev modes, Theodorsen's
wake closure) as the amplitude goes to zero and the resolution grows.

These tests hold the node lattice (numerics.lattice = "node", the default before 0.3.0 and the
paper's arrangement); the quarter lattice, the default, converges at second order to the same
theory: tests/fmu/model/test_quarter.py.

The node lattice converges at first order in 1/N (N panels, T/2N per step): its error halves from
N = 40 to N = 80, so the first-order Richardson extrapolation 2 X(80) - X(40) is the converged value
these tests compare with linear theory. These are clean, non-chaotic quantities (A* <= 0.01, a planar
wake that does not roll up), so their machine-to-machine spread is far below the bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexswim.fmu.model.linear import linear_result, p_limit
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.simulation import Simulation
from flexswim.fmu.model.steady import first_harmonic, run

pytestmark = pytest.mark.slow

TOWED_AMPLITUDE = 0.005  # A* = 0.005: the linear limit
PERIODS = 12


def towed(sigma: float, **numerics) -> Spec:
    """Towed wave swimmer, L = 1 m, f = 1 Hz, at U = omega L / sigma (sigma: reduced frequency)."""
    return Spec.model_validate(
        {
            "gait": {"amplitude": TOWED_AMPLITUDE},
            "motion": {"type": "towed", "speed": 2 * math.pi / sigma},
            "numerics": {"lattice": "node", **numerics},
        }
    )


def panel_forces(sigma: float, panels: int) -> tuple[float, float]:
    """(mean pressure thrust, lateral-force amplitude) over the last of PERIODS periods."""
    spp = 2 * panels
    sim = Simulation(towed(sigma, panels=panels, steps_per_period=spp))
    for _ in range(PERIODS * spp):
        sim.step()
    r = sim.records()
    seg = slice(1 + (PERIODS - 1) * spp, 1 + PERIODS * spp)
    lift = abs(first_harmonic(r["t"][seg], r["lateral_force"][seg], 2 * math.pi))
    return float(r["thrust"][seg].mean()), lift


@pytest.mark.parametrize("sigma", [5.0, 2 * math.pi, 15.0])
def test_towed_wave_swimmer_pressure_thrust_and_lateral_force_converge_to_linear_theory(sigma):
    """sigma = 5, 2 pi and 15 span the self-propelled range (St/A* = sigma / 2 pi: about 1 without
    drag, up to 3 and more with it). Extrapolated from N = 40 and 80 (T/80, T/160): within 1 % of
    linear theory on the mean pressure thrust and on the lateral-force amplitude (measured: within
    0.9 % and 0.6 %); the 80-panel values themselves are within 3.5 % and 2.5 %."""
    U = 2 * math.pi / sigma
    lin = linear_result(towed(sigma, method="linear"))
    thrust_lin = lin.thrust
    lift_lin = lin.lift_coefficient_amplitude * 0.5 * 1000.0 * U * U
    (t40, l40), (t80, l80) = panel_forces(sigma, 40), panel_forces(sigma, 80)
    assert abs(t80 / thrust_lin - 1) < 0.035 and abs(l80 / lift_lin - 1) < 0.025
    # First order: the 40-panel error is about twice the 80-panel one (ratio in [1.5, 3]).
    assert 1.5 < (t40 - thrust_lin) / (t80 - thrust_lin) < 3.0
    assert (2 * t80 - t40) == pytest.approx(thrust_lin, rel=0.01)
    assert (2 * l80 - l40) == pytest.approx(lift_lin, rel=0.01)


def test_free_swimmer_small_amplitude_limit_is_linear_theory_p():
    """No drag, A* = 0.01, default mass: St/A* extrapolated from N = 40 and 80 is within 1 % of linear
    theory's p = sigma*/(2 pi) (measured: 20, 40 panels give -2.6 %, -1.15 %: first order)."""
    a = 0.01
    sts = []
    for panels in (40, 80):
        numerics = {"panels": panels, "steps_per_period": 2 * panels, "lattice": "node"}
        spec = {"gait": {"amplitude": a}, "numerics": numerics}
        r = run(Spec.model_validate(spec))
        assert r.converged, r.failure
        sts.append(r.St / a)
    p = p_limit(Spec.model_validate({}))
    assert 2 * sts[1] - sts[0] == pytest.approx(p, rel=0.01), (sts, p)
    assert np.all(np.asarray(sts) < p)  # approached from below, as the resolution study shows
