"""The quarter lattice (numerics.lattice = "quarter", the default) against exact theory: its invariants,
and second-order convergence in 1/N where the node lattice converges at first order.

Exact references: Kelvin's theorem; Theodorsen's lift and Garrick's thrust (leading-edge suction
included) for the heaving plate; small-amplitude linear theory (fmu/model/linear.py, an independent
spectral solver) for the towed wave swimmer. Observed order: log2(e_40 / e_80) of the error against
the exact value (the finest pair; the 20 -> 40 pair is quoted in each docstring). Machine-to-machine
spread: these are linear-limit cases, nothing is chaotic; fastmath on against off moves their
forces by less than 1e-9 relative, far below every bound here.
"""

from __future__ import annotations

import functools
import math

import pytest
from flexswim.fmu.model.linear import linear_result, p_limit
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import first_harmonic, run
from flexswim.fmu.model.theory import garrick_heave_thrust_coefficient, theodorsen_lift
from support.physics import (
    RHO,
    assert_kelvin_every_step,
    harmonic,
    last_period,
    observed_order,
    plate_spec,
    run_periods,
)

H0 = 0.0025  # heave amplitude (m) of the unit-chord plate: h0/b = 0.005, the linear limit


def order(errors: dict[int, float]) -> float:
    return math.log2(abs(errors[40] / errors[80]))


def test_kelvin_total_circulation_is_zero_every_step():
    """Bound + wake circulation = 0 to 1e-12 of the largest bound circulation, every step: the wake's
    lattice view is linear in the bound circulation and the sheet shed in a step holds its change."""
    for spec in (
        Spec.model_validate({"motion": {"type": "towed", "speed": 0.7}, "numerics": {"wake_cutoff": 2.0}}),
        plate_spec(1.0, heave=0.05, pitch=5.0, panels=20, spp=40),
    ):
        assert spec.numerics.lattice == "quarter"
        assert_kelvin_every_step(spec)


@functools.cache
def plate_errors(k: float, panels: int) -> tuple[float, float]:
    """Heaving plate, h0/b = 0.005, dt = T/(2N), suction on: relative errors of the lift amplitude
    (Theodorsen) and of the mean thrust (Garrick) over the last of 16 periods (at k = 0.5 the start
    still moves the thrust by 4e-6 of it after 8 periods)."""
    spec = plate_spec(k, heave=H0, panels=panels, spp=2 * panels, leading_edge_suction=True)
    sim = run_periods(spec, 16)
    lift = abs(harmonic(sim, "lateral_force")) / abs(theodorsen_lift(k, 1.0, 1.0, RHO, H0, 0.0, 0.25)) - 1
    _, fx = last_period(sim, "thrust")
    thrust = fx.mean() / (0.5 * RHO) / garrick_heave_thrust_coefficient(k, H0 / 0.5) - 1
    return float(lift), float(thrust)


@pytest.mark.slow
@pytest.mark.parametrize("k", [0.5, 1.0, 2.0])
def test_heaving_plate_lift_and_thrust_converge_at_second_order(k):
    """Lift amplitude (Theodorsen) and mean thrust with the leading-edge suction (Garrick) at 20, 40
    and 80 elements. Measured (relative errors, 20 / 40 / 80):
    k = 0.5: lift -0.036 / -0.0035 / -0.0003 % (3.34, 3.36), thrust -0.013 / -0.0039 / -0.0010 % (1.73, 1.96)
    k = 1: lift -0.056 / -0.012 / -0.0022 % (2.23, 2.40),  thrust -0.026 / -0.0073 / -0.0017 % (1.83, 2.11)
    k = 2: lift -0.111 / -0.026 / -0.0060 % (2.07, 2.13),  thrust -0.040 / -0.011 / -0.0022 % (1.89, 2.25)
    (orders: log2 of the 20 -> 40 and 40 -> 80 error ratios).
    The node lattice at 40 panels: lift 1.1 / 2.0 / 1.7 % and thrust -0.01 / -0.68 / -2.18 % off, at
    first order (test_panel.py)."""
    errors = {n: plate_errors(k, n) for n in (20, 40, 80)}
    lift = {n: e[0] for n, e in errors.items()}
    thrust = {n: e[1] for n, e in errors.items()}
    assert abs(lift[40]) < 0.005 and abs(thrust[40]) < 0.005, errors  # acceptance: 0.5 % at 40
    assert abs(lift[40]) < 3e-4 and abs(thrust[40]) < 2e-4, errors  # measured: <= 0.025 %, 0.011 %
    assert order(lift) >= 1.8 and order(thrust) >= 1.8, (errors, order(lift), order(thrust))
    assert abs(lift[20]) > abs(lift[40]) > abs(lift[80]) and abs(thrust[20]) > abs(thrust[40]), errors


def test_the_time_step_error_of_the_plate_is_below_two_parts_in_ten_thousand():
    """Heaving plate, k = 1, h0/b = 0.005, 20 elements: the lift amplitude at T/20, T/40 and T/80 is
    within 0.1 % of Theodorsen at every step (measured -0.056, -0.055, -0.046 %; T/160 and T/320:
    -0.045, -0.041 %), so the lattice's error (the N -> inf limit is exact) dominates the time
    step's, whose changes stay below 2e-4. The node lattice's time step error: 0.24 % from T/20 to
    T/40 (test_convergence.py)."""
    exact = abs(theodorsen_lift(1.0, 1.0, 1.0, RHO, H0, 0.0, 0.25))
    lifts = []
    for spp in (20, 40, 80):
        sim = run_periods(plate_spec(1.0, heave=H0, panels=20, spp=spp), 8)
        lifts.append(abs(harmonic(sim, "lateral_force")) / exact - 1)
    assert max(abs(e) for e in lifts) < 0.001, lifts
    assert max(lifts) - min(lifts) < 2e-4, lifts


def towed_wave(sigma: float, amplitude: float, panels: int, **numerics) -> Spec:
    """A wave swimmer towed at U = 2 pi f L / sigma (f = 1 Hz, L = 1 m): reduced frequency sigma."""
    return Spec.model_validate(
        {
            "gait": {"amplitude": amplitude},
            "motion": {"type": "towed", "speed": 2 * math.pi / sigma},
            "numerics": {"panels": panels, "steps_per_period": 2 * panels, **numerics},
        }
    )


@functools.cache
def towed_errors(sigma: float, amplitude: float, panels: int) -> tuple[float, float]:
    """Mean thrust (the paper's pressure force) and lateral-force amplitude of the towed wave swimmer
    against linear theory, over the 12th period, dt = T/(2N), no far-wake freeze.

    Vortex core 0.005 L, chosen by convergence, not by the answer: a desingularised vortex sheet
    converges only while the core is at least about the vortex spacing U dt (the blob overlap
    condition; U dt = 0.0052 L at sigma = 15, N = 40). With a core of 0.002 L the 80-element
    lateral force at sigma = 15 moved with the run's length (-0.061 % after 12 periods, -0.111 %
    after 24) and with the core (-0.125 % at 0.0005 L): the free sheet's Kelvin-Helmholtz growth,
    not the lattice. With 0.005 L, 12 and 24 periods agree to 0.004 % at every N here, and the
    20- and 40-element results move by less than 0.03 % from the 0.002 L ones."""
    spec = towed_wave(sigma, amplitude, panels, wake_cutoff=1000.0, vortex_core=0.005)
    lin = linear_result(towed_wave(sigma, amplitude, panels, method="linear"))
    U = spec.motion.speed
    sim = run_periods(spec, 12)
    t, fx = last_period(sim, "thrust")
    _, fy = last_period(sim, "lateral_force")
    lateral = abs(first_harmonic(t, fy, 2 * math.pi)) / (lin.lift_coefficient_amplitude * 0.5 * RHO * U * U)
    return float(fx.mean() / lin.thrust - 1), float(lateral - 1)


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [5.0, 2 * math.pi, 15.0])
def test_towed_wave_thrust_and_lateral_force_converge_at_second_order(sigma):
    """Towed wave swimmer at A* = 0.001 against linear theory, 20 / 40 / 80 elements: the mean thrust
    and the lateral-force amplitude converge at order >= 1.8 and are within 1 % at 40 elements.
    Measured (relative errors, %, 20 / 40 / 80; order of the finest pair):
      sigma = 5:    thrust +0.503 / +0.146 / +0.038 (1.95), lateral -0.186 / -0.046 / -0.009 (2.34)
      sigma = 2 pi: thrust +0.536 / +0.154 / +0.040 (1.94), lateral -0.175 / -0.042 / -0.009 (2.17)
      sigma = 15:   thrust +1.066 / +0.243 / +0.055 (2.14), lateral -0.454 / -0.120 / -0.022 (2.46)
    The node lattice at A* = 0.005, 40 panels: thrust 7.4 % and 3.5 % off at sigma = 2 pi and 4 pi.

    Why A* = 0.001 and not 0.005: at A* = 0.005 the panel method's forces differ from linear theory's
    by their finite-amplitude correction, which is no discretisation error and does not shrink with N;
    on the thrust at sigma = 2 pi it is +0.029 %, as large as the 80-element lattice error itself
    (+0.040 %), so the order measured there mixes the two (1.40 at A* = 0.005; thrust at sigma = 5:
    1.60; lateral force at sigma = 15: 0.62). See test_a_finite_amplitude_sets_a_floor_to_the_towed_error."""
    errors = {n: towed_errors(sigma, 0.001, n) for n in (20, 40, 80)}
    thrust = {n: e[0] for n, e in errors.items()}
    lateral = {n: e[1] for n, e in errors.items()}
    assert abs(thrust[40]) < 0.01 and abs(lateral[40]) < 0.01, errors  # acceptance: 1 % at 40
    assert abs(thrust[40]) < 0.004 and abs(lateral[40]) < 0.002, errors  # measured: <= 0.25 %, 0.12 %
    assert order(thrust) >= 1.8 and order(lateral) >= 1.8, (errors, order(thrust), order(lateral))


@pytest.mark.slow
def test_a_finite_amplitude_sets_a_floor_to_the_towed_error():
    """Towed wave, sigma = 2 pi: the thrust's departure from linear theory at amplitude A* beyond its
    departure at A* = 0.001, d(A*, N) = e(A*, N) - e(0.001, N), is the finite-amplitude correction of
    the thrust: the same at 20, 40 and 80 elements (measured +0.0294 / +0.0293 / +0.0294 % at
    A* = 0.005), and growing as A*^2 (theory: d(0.0025) / d(0.005) = (6.25 - 1) / (25 - 1) = 0.219;
    measured 0.0064 / 0.0294 = 0.218). At A* = 0.005 it is as large as the 80-element lattice error
    (+0.040 % at A* = 0.001), which is why the order test runs at A* = 0.001: at A* = 0.005 the
    error against linear theory stops shrinking at second order for a reason that is not the lattice."""
    sigma = 2 * math.pi
    base = {n: towed_errors(sigma, 0.001, n)[0] for n in (20, 40, 80)}
    d5 = {n: towed_errors(sigma, 0.005, n)[0] - base[n] for n in (20, 40, 80)}
    d25 = towed_errors(sigma, 0.0025, 40)[0] - base[40]
    assert d5[40] > 0, d5
    assert max(d5.values()) - min(d5.values()) < 0.1 * d5[40], d5  # independent of N: not the lattice
    assert abs(d25 / d5[40] - 5.25 / 24) < 0.02, (d25, d5)  # grows as A*^2
    assert d5[80] > 0.5 * base[80], (d5, base)  # a floor of the size of the finest lattice's error


@pytest.mark.slow
def test_free_swimmer_small_amplitude_is_linear_theory_p():
    """Free swimmer without drag at A* = 0.01, default mass, T/40 at every N (the lattice alone),
    tolerance 1e-6 (the judge's floor here: at 1e-7 the residual stalls near 1.5e-6 for 500
    periods): St/A* at 20 (the default) and 40 elements is within 0.2 % of linear theory's p =
    sigma*/(2 pi), and converges in N at second order. Measured (AMD EPYC, 2026-12-24): St/A* =
    1.0079683, 1.0080289, 1.0080424 at 20, 40, 80 elements (160: 1.0080469), order 2.17 (then
    1.58, the last difference 5e-6 near the judge's floor), +0.022 % to +0.030 % from p: the
    finite amplitude's O(A*^2), not the lattice. The node lattice: -0.52 % and -0.25 % (first order)."""
    a = 0.01
    p = p_limit(Spec.model_validate({}))
    st = []
    for panels in (20, 40, 80):
        spec = {"gait": {"amplitude": a}, "numerics": {"panels": panels, "tolerance": 1e-6}}
        r = run(Spec.model_validate(spec))
        assert r.converged, r.failure
        assert r.St is not None
        st.append(r.St / a)
    for x in st[:2]:
        assert abs(x / p - 1) < 0.002, (st, p)
    order = observed_order(*st)
    assert order >= 1.8, (st, order)
