"""The node lattice (numerics.lattice = "node", the paper's arrangement) against exact theory and its
own invariants, for both of its shedding schemes; the quarter lattice, the default: test_quarter.py.

Exact references: Kelvin's theorem, the added mass of a flat plate, Wagner's function (exact, from
its Laplace integral; R. T. Jones's fit is within 1.1 % of it), Theodorsen's lift, Garrick's thrust.
Machine-to-machine spread: the plate cases are in the linear limit, where nothing is chaotic; with
numba's fastmath off (FLEXSWIM_FASTMATH=0) against on, their forces agree to better than 1e-9
relative, so every bound below is far above 3x that spread.
"""

import math

import numpy as np
import pytest
from flexswim.fmu.model import linear
from flexswim.fmu.model.gaits import RigidPlate
from flexswim.fmu.model.lattice import shed_segment
from flexswim.fmu.model.panel import BodyState, VortexFlow
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.theory import (
    added_mass_normal,
    garrick_heave_thrust_coefficient,
    theodorsen_lift,
    wagner,
    wagner_jones,
)
from flexswim.fmu.model.vortex import segment_velocity
from support import physics
from support.physics import RHO, assert_kelvin_every_step, harmonic, last_period, run_periods


def plate_spec(*args, **kwargs) -> Spec:
    """support.physics.plate_spec on the node lattice."""
    return physics.plate_spec(*args, **{"lattice": "node", **kwargs})


@pytest.mark.parametrize("shedding", ["segment", "point"])
def test_kelvin_total_circulation_is_zero_every_step(shedding):
    """Bound + wake circulation = 0 to 1e-12 of the largest bound circulation, every step."""
    for spec in (
        Spec.model_validate(
            {
                "motion": {"type": "towed", "speed": 0.7},
                "numerics": {"wake_cutoff": 2.0, "shedding": shedding, "lattice": "node"},
            }
        ),
        plate_spec(1.0, heave=0.05, pitch=5.0, panels=20, spp=40, shedding=shedding),
    ):
        assert_kelvin_every_step(spec)


@pytest.mark.parametrize("panels", [20, 80])
def test_added_mass_of_a_plate_converges_to_rho_pi_c2_over_4(panels):
    """Impulsive normal motion, no wake: impulse / velocity is the added mass, rho pi c^2 / 4.

    The node-vortex lattice gives exactly (1 + 1/N) times it: first-order convergence in N.
    """
    plate = RigidPlate(1.0, 0.0, 0.0, 0.0, 0.5, panels)
    x, y, u, v = plate.shape(0.0, 0.0)
    flow = VortexFlow(1.0, RHO, 0.02, 1e9)
    sol = flow.start(BodyState(x, y, u, v + 1.0))
    ratio = sol.impulse[1] / added_mass_normal(1.0, RHO)
    assert ratio == pytest.approx(1.0 + 1.0 / panels, rel=1e-9)
    assert abs(sol.impulse[0]) < 1e-12


def wagner_run(panels, alpha_deg=1.0, steps_per_chord=None, s_end=40.0, shedding="segment"):
    alpha = math.radians(alpha_deg)
    c, U = 1.0, 1.0
    dt = (steps_per_chord and c / steps_per_chord) or 1.0 / panels
    plate = RigidPlate(c, 0.0, 0.0, 0.0, 0.5, panels, incidence=alpha)
    flow = VortexFlow(c, RHO, 0.02, 1e9, shedding=shedding)

    def body(t):
        x, y, u, v = plate.shape(0.0, 0.0)
        return BodyState(x + U * t, y, u + U, v)

    flow.start(body(0.0))
    s, cl = [], []
    for n in range(1, int(s_end * c / (2 * U * dt)) + 1):
        t = n * dt
        flow.convect_wake(dt)
        b = body(t)
        sol = flow.solve(b, t)
        flow.commit(b, sol)
        s.append(2 * U * t / c)
        cl.append(sol.force_pressure[1] / (0.5 * RHO * U * U * c) / (2 * math.pi * alpha))
    return np.array(s), np.array(cl)


def test_impulsive_start_follows_wagner():
    """Lift after an impulsive start at 1 degree: Wagner within 2 % for s >= 1, -> 2 pi alpha."""
    s, ratio = wagner_run(20, s_end=200.0)
    probe = np.array([1.0, 2.0, 5.0, 10.0, 20.0, 50.0])
    idx = [int(np.argmin(abs(s - p))) for p in probe]
    exact = wagner(s[idx])
    np.testing.assert_allclose(ratio[idx], exact, rtol=0.02)
    # R. T. Jones's fit (docs/MODEL.md) deviates from the exact function by up to 1.1 %.
    np.testing.assert_allclose(ratio[idx], wagner_jones(s[idx]), rtol=0.032)
    assert ratio[-1] == pytest.approx(1.0, rel=0.01)  # steady state: C_L = 2 pi alpha
    assert ratio[-1] == pytest.approx(float(wagner(s[-1])), rel=0.005)


def test_impulsive_start_follows_wagner_with_point_shedding():
    """The paper's shedding (one point vortex a step, a quarter of the trailing edge's last
    displacement behind it), 40 panels, U dt = c/40: lift within 5 % of Wagner for s >= 1
    (measured 4.6 % at s = 1, 2.8 % at s = 2, 1.3 % at s = 5) and within 0.5 % at s = 50
    (measured 0.01 %); the error at s = 1 shrinks with the panels (6.5 % at 20)."""
    probe = np.array([1.0, 2.0, 5.0, 10.0, 20.0, 50.0])
    errs = {}
    for n in (20, 40):
        s, ratio = wagner_run(n, s_end=50.0 if n == 40 else 1.2, shedding="point")
        p = probe if n == 40 else probe[:1]
        idx = [int(np.argmin(abs(s - q))) for q in p]
        errs[n] = ratio[idx] / wagner(s[idx]) - 1
    assert np.abs(errs[40]).max() < 0.05, errs
    assert abs(errs[40][-1]) < 0.005, errs
    assert abs(errs[40][0]) < 0.8 * abs(errs[20][0]), errs


def test_wagner_error_shrinks_with_panels():
    """First-order convergence in N of the early lift (s = 1): the error halves per doubling."""
    errs = []
    for n in (20, 40):
        s, ratio = wagner_run(n, s_end=1.2)
        i = int(np.argmin(abs(s - 1.0)))
        errs.append(abs(ratio[i] / wagner(s[i]) - 1))
    assert errs[1] < 0.65 * errs[0]


def test_shed_segment_solves_the_lattice_condition():
    """The start s0 of the newest sheet segment solves its consistency condition, and tends to
    ell exp(digamma(1/2)) as the segment shrinks."""
    from scipy.special import digamma

    for h in (1e-4, 0.05, 0.3, 1.0, 3.0, 30.0):
        b = shed_segment(1.0, h) / h
        lhs = digamma(b + 1.5) - math.log1p(1 / b)
        assert lhs == pytest.approx(digamma(0.5) + math.log(1.0 / h), abs=1e-10)
    assert shed_segment(1.0, 1e-12) == pytest.approx(math.exp(digamma(0.5)), rel=1e-12)


def test_segment_velocity_is_the_integral_of_point_vortices():
    from flexswim.fmu.model.vortex import influence

    px, py = np.array([0.3, -0.2]), np.array([0.1, 0.05])
    u, v = segment_velocity(px, py, 0.0, 0.0, 0.6, 0.8, 0.5)
    s = (np.arange(20000) + 0.5) / 20000 * 0.5
    ku, kv = influence(px, py, 0.6 * s, 0.8 * s, 0.0)
    np.testing.assert_allclose(u, ku.mean(axis=1), rtol=1e-7)
    np.testing.assert_allclose(v, kv.mean(axis=1), rtol=1e-7)


@pytest.mark.parametrize("k", [0.25, 0.5, 1.0, 2.0])
@pytest.mark.parametrize("motion", ["heave", "pitch"])
def test_theodorsen_lift_amplitude_and_phase(k, motion):
    """Lift of a heaving or pitching plate (h0/c = 0.01 or 1 degree about the quarter chord):
    amplitude within 2 % and phase within 2 degrees of Theodorsen, after the start has decayed."""
    heave, pitch = (0.01, 0.0) if motion == "heave" else (0.0, 1.0)
    spec = plate_spec(k, heave=heave, pitch=pitch, phase=0.0, panels=80, spp=40)
    sim = run_periods(spec, 8)
    got = harmonic(sim, "lateral_force")
    exact = theodorsen_lift(k, 1.0, 1.0, RHO, heave, math.radians(pitch), 0.25)
    assert abs(got) == pytest.approx(abs(exact), rel=0.02)
    assert abs(math.degrees(np.angle(got / exact))) < 2.0


@pytest.mark.parametrize("k", [0.25, 0.5, 1.0, 2.0])
@pytest.mark.parametrize("motion", ["heave", "pitch"])
def test_theodorsen_lift_with_point_shedding(k, motion):
    """The paper's point shedding at 80 panels and T/40: lift amplitude within 3 % and phase within
    1.5 degrees of Theodorsen (measured at most 2.4 % and 0.8 degrees, at k = 2). Its error grows
    as U dt shrinks against the panel length: at T/160 it is 4.9 % (heave, k = 2)."""
    heave, pitch = (0.01, 0.0) if motion == "heave" else (0.0, 1.0)
    spec = plate_spec(k, heave=heave, pitch=pitch, phase=0.0, panels=80, spp=40, shedding="point")
    sim = run_periods(spec, 8)
    got = harmonic(sim, "lateral_force")
    exact = theodorsen_lift(k, 1.0, 1.0, RHO, heave, math.radians(pitch), 0.25)
    assert abs(got) == pytest.approx(abs(exact), rel=0.03)
    assert abs(math.degrees(np.angle(got / exact))) < 1.5


def garrick_error(k, panels, spp, h0=0.0025, **numerics):
    """Relative error of a heaving plate's mean thrust (suction included) against Garrick, last of
    8 periods (the start's influence on it is below 1e-4 by then)."""
    spec = plate_spec(k, heave=h0, panels=panels, spp=spp, leading_edge_suction=True, **numerics)
    sim = run_periods(spec, 8)
    _, fx = last_period(sim, "thrust")
    return fx.mean() / (0.5 * RHO) / garrick_heave_thrust_coefficient(k, h0 / 0.5) - 1, sim


@pytest.mark.parametrize("k", [0.5, 1.0, 2.0])
def test_garrick_thrust_with_suction_and_none_without(k):
    """Heaving plate in the linear limit (h0/b = 0.005), 80 panels, T/160, default vortex core:
    mean thrust with leading-edge suction within 2 % of Garrick (measured +0.10, -0.29, -1.15 % at
    k = 0.5, 1, 2: the node-vortex lattice's first-order error in the panels, which halves from
    40 panels, -0.68 and -2.18 %, checked here for k >= 1). Margin: the bound is 1.7x the largest
    error, and the machine spread of these thrusts (fastmath on against off) is 3e-16 relative.
    With pressure alone the force is normal to the plate, so its mean thrust is zero to round-off."""
    err, sim = garrick_error(k, 80, 160, vortex_core=0.02)
    assert abs(err) < 0.02, err
    if k >= 1.0:
        coarse, _ = garrick_error(k, 40, 80, vortex_core=0.02)
        assert abs(err) < 0.65 * abs(coarse), (coarse, err)
    _, px = last_period(sim, "pressure_x")
    _, py = last_period(sim, "pressure_y")
    assert np.abs(px).max() <= 1e-12 * np.abs(py).max()


def test_suction_depends_neither_on_the_vortex_core_nor_on_the_time_step():
    """The suction is the in-plane force on the node vortices: it sees the wake through the exact
    kernel and needs no time differences of the wake, so a tenfold smaller core and a halved time
    step change the heaving plate's mean thrust (k = 2, 40 panels, h0/b = 0.005) by < 0.1 % of it
    (measured 0.013 %). Its former definition, the impulse force minus the pressure force, moved by
    4.2 % between the same two runs (-6.7 % and -2.5 % from Garrick)."""
    a, _ = garrick_error(2.0, 40, 80, vortex_core=0.02)
    b, _ = garrick_error(2.0, 40, 160, vortex_core=0.002)
    assert abs(a - b) < 0.001, (a, b)


@pytest.mark.slow
def test_suction_of_a_waving_swimmer_converges_to_linear_theory():
    """Towed wave swimmer in the linear limit (A* = 0.005, U = 0.4 m/s, 12 periods, dt = T/(2N)):
    the mean suction converges to small-amplitude linear theory's (fmu/model/linear.py, an
    independent spectral solver) at first order in N: its error halves from 40 to 80 panels
    (measured -18.4 and -9.2 %), and the first-order extrapolation 2 S(80) - S(40) is within 1 %
    (measured -0.08 %). The former impulse-minus-pressure suction was -56 and -40 % off."""
    errs = []
    for n in (40, 80):
        spec = Spec.model_validate(
            {
                "gait": {"amplitude": 0.005},
                "motion": {"type": "towed", "speed": 0.4},
                "numerics": {
                    "panels": n,
                    "steps_per_period": 2 * n,
                    "leading_edge_suction": True,
                    "lattice": "node",
                },
            }
        )
        exact = linear.swimmer_forces(spec, 0.4)[0].suction
        sim = run_periods(spec, 12)
        _, sx = last_period(sim, "suction_x")
        errs.append(sx.mean() / exact - 1)
    assert abs(errs[1]) < 0.6 * abs(errs[0]), errs
    assert abs(2 * errs[1] - errs[0]) < 0.01, errs


def test_point_shedding_converges_to_the_segment_scheme():
    """Heaving plate, k = 1, h0/b = 0.005, dt = T/(2N): the point scheme's mean thrust (suction
    included) and lift amplitude approach the default scheme's as N grows. Measured differences
    (point - segment, relative): thrust 4.5, 2.9, 1.9 % and lift 6.2, 4.4, 3.1 % at N = 20, 40, 80,
    about N^-0.6 along this path (U dt is 1.6 panel lengths throughout)."""
    diffs = []
    for n in (20, 80):
        seg_err, seg = garrick_error(1.0, n, 2 * n)
        pt_err, pt = garrick_error(1.0, n, 2 * n, shedding="point")
        lift = abs(harmonic(pt, "lateral_force")) / abs(harmonic(seg, "lateral_force")) - 1
        diffs.append(((1 + pt_err) / (1 + seg_err) - 1, lift))
    (t20, l20), (t80, l80) = diffs
    assert 0 < t80 < 0.6 * t20 and t80 < 0.025, diffs
    assert 0 < l80 < 0.6 * l20 and l80 < 0.04, diffs


@pytest.mark.slow
def test_impulse_normal_force_equals_pressure_force_on_a_plate():
    """Flat plate heaving and pitching: the vortex-impulse force's normal component equals the
    pressure force within 1 % at N = 160 (largest gap over a period, relative to the largest
    force), with dt = T / (2 N); the gap is O(1/N) at that ratio: it halves from N = 80 to 160."""
    gaps = []
    for panels in (80, 160):
        spec = plate_spec(1.0, heave=0.01, pitch=1.0, phase=90.0, panels=panels, spp=2 * panels)
        sim = run_periods(spec, 6)
        r = sim.records()
        n = spec.numerics.steps_per_period
        # Pitch is small: the normal is (-sin a, cos a); project both forces on it.
        t = r["t"][-n:]
        a = np.radians(1.0) * np.sin(2 * math.pi * spec.gait.frequency * t + math.pi / 2)
        nx, ny = -np.sin(a), np.cos(a)
        fi = r["impulse_x"][-n:] * nx + r["impulse_y"][-n:] * ny
        fp = r["pressure_x"][-n:] * nx + r["pressure_y"][-n:] * ny
        gaps.append(np.abs(fi - fp).max() / np.abs(fp).max())
    assert gaps[1] < 0.01
    assert gaps[1] < 0.6 * gaps[0]


def _across_head_tangent(panels):
    spec = Spec.model_validate(
        {"motion": {"type": "towed", "speed": 0.7}, "numerics": {"panels": panels, "lattice": "node"}}
    )
    sim = run_periods(spec, 3)
    r = sim.records()
    n = spec.numerics.steps_per_period
    across = []
    for i in range(len(r["t"]) - n, len(r["t"])):
        x, y, _, _ = sim.gait.shape(r["theta"][i], sim.omega)
        tx, ty = x[1] - x[0], y[1] - y[0]
        norm = math.hypot(tx, ty)
        dx = r["impulse_x"][i] - r["pressure_x"][i]
        dy = r["impulse_y"][i] - r["pressure_y"][i]
        across.append((-dx * ty + dy * tx) / norm)
    return np.abs(across).max() / np.abs(r["pressure_y"][-n:]).max()


def test_suction_is_along_the_head_tangent_on_a_curved_swimmer():
    """Towed wave swimmer: impulse force minus pressure force is the leading-edge suction, so its
    component across the head tangent vanishes with resolution: < 1 % of the peak lateral force
    at N = 80, and at least halved from N = 20."""
    coarse, fine = _across_head_tangent(20), _across_head_tangent(80)
    assert fine < 0.01
    assert fine < 0.5 * coarse
