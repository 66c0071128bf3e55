"""Small-amplitude linear theory (fmu/model/linear.py) against exact results.

References: Theodorsen's lift and moment and Garrick's heave thrust (closed forms in
fmu/model/theory.py, the moment written out below); the thin-aerofoil integral equation itself
(Biot-Savart of bound and wake vorticity, by quadrature, must give back the body's normal velocity);
energy conservation (power = U x thrust + wake energy flux); Newton's law for the recoil; exact
scaling laws of a quadratic thrust. No published waving-plate table was found to compare with.
"""

import math
import time

import numpy as np
import pytest
from flexswim.fmu.model import linear
from flexswim.fmu.model.results import RESULT_FIELDS, TOWED_FIELDS, CaseResult
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.theory import garrick_heave_thrust_coefficient, theodorsen, theodorsen_lift
from scipy.special import exp1, hankel2

RHO = 1000.0


def wave_spec(
    a_star=0.2,
    mass=100.0,
    com="centroid",
    cp=0.0,
    alpha=0.0,
    suction=False,
    length=1.0,
    frequency=1.0,
    viscosity=1e-6,
):
    return Spec.model_validate(
        {
            "gait": {"amplitude": a_star * length, "frequency": frequency},
            "body": {"length": length, "mass": mass, "com": com},
            "fluid": {"viscosity": viscosity},
            "drag": {"cp": cp, "alpha": alpha},
            "numerics": {"leading_edge_suction": suction},
        }
    )


def wave_shape(length=1.0, amplitude=0.2, eps=0.25):
    """H(s) of y = 0.5 A (s/L + eps)/(1 + eps) sin(2 pi s / L - omega t), y = Re[H e^{i omega t}]."""
    return lambda s: 0.5 * amplitude * (s / length + eps) / (1 + eps) * 1j * np.exp(-2j * np.pi * s / length)


def theodorsen_moment_mid_chord(k, U, chord, rho, heave, pitch, pivot):
    """Theodorsen's pitching moment about the pivot (nose-up positive, h positive down, pivot a
    semichords aft of mid-chord), moved to mid-chord: M_mid = M_a - a b L.
        M_a = pi rho b^2 [b a h'' - U b (1/2 - a) a' - b^2 (1/8 + a^2) a'']
              + 2 pi rho U b^2 (a + 1/2) C(k) [h' + U a + b (1/2 - a) a'].
    Complex amplitudes in the convention of theory.py (heave positive up: h = -heave)."""
    b, a = 0.5 * chord, 2.0 * pivot - 1.0
    w = k * U / b
    h = -complex(heave)
    hd, hdd = 1j * w * h, -w * w * h
    al = complex(pitch)
    ad, add = 1j * w * al, -w * w * al
    m_a = math.pi * rho * b * b * (b * a * hdd - U * b * (0.5 - a) * ad - b * b * (0.125 + a * a) * add)
    m_a += 2 * math.pi * rho * U * b * b * (a + 0.5) * theodorsen(k) * (hd + U * al + b * (0.5 - a) * ad)
    return m_a - a * b * theodorsen_lift(k, U, chord, rho, heave, pitch, pivot)


# --- (a) exact special cases --------------------------------------------------------------------


def test_theodorsen_function_modified_bessel_form_equals_hankel_form():
    """theory.theodorsen, computed as K1(ik)/(K0(ik) + K1(ik)), equals Theodorsen's H1/(H1 + i H0)
    (Hankel functions of the second kind), for numbers and for an array of k."""
    ks = np.array([0.01, 0.1, 0.5, 1.0, 3.0, 20.0])
    hankel = hankel2(1, ks) / (hankel2(1, ks) + 1j * hankel2(0, ks))
    assert np.abs(theodorsen(ks) - hankel).max() < 1e-12
    for k, c in zip(ks, hankel, strict=True):
        assert isinstance(theodorsen(float(k)), complex) and abs(theodorsen(float(k)) - c) < 1e-12


@pytest.mark.parametrize("k", [0.05, 0.3, 1.0, 4.0])
@pytest.mark.parametrize("pivot", [0.0, 0.25, 0.7])
@pytest.mark.parametrize("motion", ["heave", "pitch", "both"])
def test_lift_and_moment_match_theodorsen(k, pivot, motion):
    """Rigid plate heaving and pitching about a pivot: lift (theory.theodorsen_lift) and the moment
    about mid-chord (Theodorsen's formula above) to 1e-6 relative."""
    L, U = 1.0, 1.3
    omega = 2 * k * U / L
    heave = 0.004 if motion != "pitch" else 0.0
    pitch = 0.01 * complex(math.cos(0.7), math.sin(0.7)) if motion != "heave" else 0.0
    f = linear.plate_forces(lambda s: heave + (pivot * L - s) * pitch + 0 * s, U, omega, RHO, L)
    lift = theodorsen_lift(k, U, L, RHO, heave, pitch, pivot)
    moment = theodorsen_moment_mid_chord(k, U, L, RHO, heave, pitch, pivot)
    assert abs(f.lateral_force - lift) <= 1e-6 * abs(lift)
    assert abs(f.moment - moment) <= 1e-6 * abs(moment)


@pytest.mark.parametrize("k", [0.05, 0.3, 1.0, 3.0])
def test_heave_garrick_thrust_with_suction_and_none_without(k):
    """Pure heave: mean suction / (0.5 rho U^2 c) equals Garrick's C_T to 1e-6; the mean pressure
    thrust is zero (below 1e-6 of the suction)."""
    L, U, h0 = 1.0, 0.9, 0.005
    f = linear.plate_forces(lambda s: h0 + 0 * s, U, 2 * k * U / L, RHO, L)
    ct = garrick_heave_thrust_coefficient(k, h0 / (0.5 * L))
    assert abs(f.thrust / (0.5 * RHO * U * U * L) - ct) <= 1e-6 * ct
    assert abs(f.thrust_pressure) <= 1e-6 * f.suction


def test_towed_heave_spec_gives_garrick_and_theodorsen_coefficients():
    """The spec path (linear_result, towed heave_pitch plate): thrust_coefficient = Garrick's C_T
    with suction, 0 without; lift_coefficient_amplitude = |Theodorsen lift| / (0.5 rho U^2 c)."""
    U, f, L, h0 = 1.5, 0.8, 0.5, 0.0025
    k = math.pi * f * L / U
    for suction in (True, False):
        spec = Spec.model_validate(
            {
                "gait": {"type": "heave_pitch", "heave": h0, "pitch": 0.0, "frequency": f},
                "body": {"length": L},
                "motion": {"type": "towed", "speed": U},
                "numerics": {"leading_edge_suction": suction},
            }
        )
        r = linear.linear_result(spec)
        q = 0.5 * RHO * U * U * L
        ct = garrick_heave_thrust_coefficient(k, h0 / (0.5 * L)) if suction else 0.0
        assert abs(r.thrust_coefficient - ct) <= 1e-6 * garrick_heave_thrust_coefficient(k, h0 / (0.5 * L))
        lift = abs(theodorsen_lift(k, U, L, RHO, h0, 0.0, 0.25)) / q
        assert abs(r.lift_coefficient_amplitude - lift) <= 1e-6 * lift
        assert r.A_star == pytest.approx(2 * h0 / L, rel=1e-12)


# --- the integral equation and the closed-form integrals ----------------------------------------


@pytest.mark.parametrize("sigma", [3.0, 2 * math.pi, 12.0])
def test_pressure_solves_the_thin_aerofoil_equation(sigma):
    """From the pressure jump alone, rebuild the vortex sheet and its wake and check the defining
    equation. D = Delta p / rho = (d/dt + U d/dx) [phi] gives [phi](x) = (b/U) int_{-1}^x
    e^{-ik(x-x')} D dx', the bound sheet gamma = (D - i omega [phi]) / U and the wake
    gamma_w = -(ik/b) Gamma e^{-ik(x-1)}, Gamma = [phi](tail); the Biot-Savart upwash of both
    (principal value by subtraction, wake by the exponential integral) must equal the body's
    w = i omega H + U dH/ds at points along the chord (1e-9 of max |w|), and Gamma must equal
    the Kelvin/Theodorsen bound circulation of PlateForces (1e-9)."""
    L, U = 1.0, 2 * math.pi / sigma
    omega, b = 2 * math.pi, 0.5
    k = omega * b / U
    shape = wave_shape(L)
    gx, gw = np.polynomial.legendre.leggauss(80)

    def d_sin(theta):  # D sin(theta), smooth in the Glauert angle
        s = 0.5 * L * (1 - np.cos(theta))
        return linear.pressure_jump(shape, U, omega, RHO, L, s) / RHO * np.sin(theta)

    def phi_jump(theta):
        tp = 0.5 * np.multiply.outer(theta, gx + 1)
        wp = 0.5 * np.multiply.outer(theta, gw)
        x, xp = -np.cos(theta)[:, None], -np.cos(tp)
        return (b / U) * np.sum(wp * np.exp(-1j * k * (x - xp)) * d_sin(tp.ravel()).reshape(tp.shape), axis=1)

    gamma_tail = phi_jump(np.array([math.pi]))[0]
    forces = linear.plate_forces(shape, U, omega, RHO, L)
    assert abs(gamma_tail - forces.bound_circulation) <= 1e-9 * abs(forces.bound_circulation)

    ox, ow = np.polynomial.legendre.leggauss(200)
    ph, pw = 0.5 * math.pi * (ox + 1), 0.5 * math.pi * ow

    def g_sin(theta):  # gamma sin(theta)
        return (d_sin(theta) - 1j * omega * phi_jump(theta) * np.sin(theta)) / U

    g_nodes = g_sin(ph)
    c = linear.chebyshev_coefficients(shape, L)
    cheb = np.polynomial.chebyshev
    errors, scale = [], []
    for x0 in (-0.9, -0.5, -0.1, 0.3, 0.6, 0.9):
        th0 = math.acos(-x0)
        v_plate = np.sum(pw * (g_nodes - g_sin(np.array([th0]))[0]) / (math.cos(th0) - np.cos(ph))) / (
            2 * math.pi
        )
        v_wake = (
            -(1j * k / b) * gamma_tail / (2 * math.pi) * np.exp(-1j * k * (x0 - 1)) * exp1(1j * k * (1 - x0))
        )
        w = 1j * omega * cheb.chebval(x0, c) + (U / b) * cheb.chebval(x0, cheb.chebder(c))
        errors.append(abs(v_plate + v_wake - w))
        scale.append(abs(w))
    assert max(errors) <= 1e-9 * max(scale)


def test_closed_form_integrals_equal_quadrature_of_the_pressure():
    """F_y = int Delta p ds, M = int (L/2 - s) Delta p ds, T_p = <int Delta p dy/ds ds> and
    P = -<int Delta p dy/dt ds>, by 400-point Gauss-Legendre in the Glauert angle of the pressure
    distribution, equal the exact closed forms of PlateForces (1e-10 relative)."""
    L, U, omega = 0.8, 0.7, 5.0
    shape = wave_shape(L, 0.1, 0.4)
    c = linear.chebyshev_coefficients(shape, L)
    f = linear.plate_forces(c, U, omega, RHO, L)
    gx, gw = np.polynomial.legendre.leggauss(400)
    th, wt = 0.5 * math.pi * (gx + 1), 0.5 * math.pi * gw
    s = 0.5 * L * (1 - np.cos(th))
    ds = 0.5 * L * np.sin(th) * wt
    dp = linear.pressure_jump(c, U, omega, RHO, L, s)
    x = 2 * s / L - 1
    cheb = np.polynomial.chebyshev
    H, dH = cheb.chebval(x, c), cheb.chebval(x, cheb.chebder(c)) * 2 / L
    checks = [
        (np.sum(dp * ds), f.lateral_force),
        (np.sum((0.5 * L - s) * dp * ds), f.moment),
        (0.5 * np.real(np.sum(dp * np.conj(dH) * ds)), f.thrust_pressure),
        (-0.5 * np.real(np.sum(dp * np.conj(1j * omega * H) * ds)), f.power),
    ]
    for quad, exact in checks:
        assert abs(quad - exact) <= 1e-10 * abs(exact)


# --- (b) spectral convergence -------------------------------------------------------------------


def test_spectral_convergence_in_the_number_of_modes():
    """The wave gait with recoil (centroid, M = 100 kg/m, sigma = 2 pi): errors of T_p, suction,
    power and |F_y| against 48 modes fall by at least 10x per 2 added modes from 8 modes until
    round-off (1e-12), and are below 1e-11 from 20 modes."""
    spec = wave_spec()
    ref, _ = linear.swimmer_forces(spec, 1.0, modes=48)

    def errors(n):
        f, _ = linear.swimmer_forces(spec, 1.0, modes=n)
        pairs = [
            (f.thrust_pressure, ref.thrust_pressure),
            (f.suction, ref.suction),
            (f.power, ref.power),
            (abs(f.lateral_force), abs(ref.lateral_force)),
        ]
        return np.array([abs(a - b) / abs(b) for a, b in pairs])

    modes = list(range(8, 22, 2))
    errs = [errors(n) for n in modes]
    for e0, e1 in zip(errs[:-1], errs[1:], strict=True):
        assert np.all((e1 <= 0.1 * e0) | (e1 < 1e-12))
    assert np.all(errs[modes.index(20)] < 1e-11)
    assert np.all(errs[0] > 1e-4)  # the test starts from a visibly unconverged count


# --- (c) energy balance ---------------------------------------------------------------------------


@pytest.mark.parametrize("com", ["centroid", "midpoint"])
@pytest.mark.parametrize("sigma", [2.0, 2 * math.pi, 20.0])
def test_energy_balance_of_the_swimmer(com, sigma):
    """Mean power delivered to the fluid = U (pressure thrust + suction) + wake energy flux
    rho omega |Gamma|^2 / 8, to 1e-6 relative, for the recoiling wave swimmer."""
    spec = wave_spec(com=com)
    U = 2 * math.pi / sigma
    f, _ = linear.swimmer_forces(spec, U)
    assert abs(f.power - U * f.thrust - f.wake_energy_flux) <= 1e-6 * abs(f.power)
    assert f.wake_energy_flux > 0 and f.suction > 0


def test_energy_balance_for_an_arbitrary_deflection():
    """Random complex Chebyshev coefficients (decaying like n^-2): the same balance to 1e-6."""
    rng = np.random.default_rng(7)
    for _ in range(5):
        c = (rng.normal(size=14) + 1j * rng.normal(size=14)) / (1 + np.arange(14)) ** 2
        U, omega = rng.uniform(0.3, 3.0), rng.uniform(0.5, 10.0)
        f = linear.plate_forces(c, U, omega, RHO, 1.0)
        assert abs(f.power - U * f.thrust - f.wake_energy_flux) <= 1e-6 * abs(f.power)


# --- recoil and self-propulsion ---------------------------------------------------------------------


@pytest.mark.parametrize("com", ["centroid", "midpoint"])
@pytest.mark.parametrize("mass", [10.0, 12.5, 100.0])
def test_recoil_satisfies_newton(com, mass):
    """M (i omega)^2 h = F_y of the whole deflection (1e-12 relative): the coupled problem is solved
    exactly; with the centroid convention h is also the chord mean of the whole deflection."""
    spec = wave_spec(mass=mass, com=com)
    omega = 2 * math.pi
    f, h = linear.swimmer_forces(spec, 0.9)
    assert abs(-mass * omega**2 * h - f.lateral_force) <= 1e-12 * abs(f.lateral_force)
    assert abs(h) > 0


def test_st_over_a_star_at_tiny_amplitude_equals_p_limit():
    """(d) Without drag St/A* from linear_result (a root in U of the dimensional thrust) equals
    p_limit (a root in sigma) to 1e-9, at A* = 1e-4 and at A* = 0.2 (the thrust is exactly quadratic)."""
    for com in ("centroid", "midpoint"):
        p = linear.p_limit(wave_spec(com=com))
        for a_star in (1e-4, 0.2):
            r = linear.linear_result(wave_spec(a_star=a_star, com=com))
            assert r.converged and r.method == "linear"
            assert abs(r.St / r.A_star - p) <= 1e-9 * p
            assert abs(r.thrust) <= 1e-9 * r.power / r.U


@pytest.mark.parametrize("cp,alpha", [(0.01, 0.0), (0.1, 0.0), (0.0, 4.0)])
def test_thrust_balances_drag_at_the_returned_speed(cp, alpha):
    """(e) T(U) = 0.5 rho (2L) U^2 (C_P + (4/3) alpha / sqrt(U L / nu)) to 1e-9 at the returned U,
    which is below the drag-free speed."""
    spec = wave_spec(cp=cp, alpha=alpha, length=0.08, mass=0.08, frequency=5.0)
    r = linear.linear_result(spec)
    U, L, nu = r.U, 0.08, 1e-6
    drag = 0.5 * RHO * 2 * L * U * U * (cp + (4 / 3) * alpha / math.sqrt(U * L / nu))
    assert r.converged and r.drag == pytest.approx(drag, rel=1e-12)
    assert abs(r.thrust - drag) <= 1e-9 * drag
    free = linear.linear_result(wave_spec(length=0.08, mass=0.08, frequency=5.0))
    assert U < free.U


def test_pressure_drag_law_depends_on_cp_over_a_star_squared_only():
    """Quadratic thrust and C_F = 0: St/A* is a function of C_P / A*^2 alone (1e-9)."""
    a = linear.linear_result(wave_spec(a_star=0.05, cp=0.003))
    b = linear.linear_result(wave_spec(a_star=0.1, cp=0.012))
    assert abs(a.St / a.A_star - b.St / b.A_star) <= 1e-9 * a.St / a.A_star


def test_mass_dependence_of_p():
    """(f) p_limit for M / (rho L^2) = 0.1, 0.0125, 0.01. With Newton on the centroid St moves by
    under 2 % over that range, through the recoil (docs/MODEL.md section 6; linear theory: 1.65 %,
    1.0078 -> 0.9913); with the spine-point convention far more (linear theory: 12 %)."""
    centroid = [linear.p_limit(wave_spec(mass=m * RHO)) for m in (0.1, 0.0125, 0.01)]
    midpoint = [linear.p_limit(wave_spec(mass=m * RHO, com="midpoint")) for m in (0.1, 0.0125, 0.01)]
    spread_c = (max(centroid) - min(centroid)) / centroid[0]
    spread_m = (max(midpoint) - min(midpoint)) / midpoint[0]
    assert spread_c < 0.02
    assert spread_m > 5 * spread_c


def test_heavy_body_tends_to_the_towed_swimmer():
    """M -> infinity: the free swimmer's recoil h and its thrust change from the towed (no recoil)
    one both vanish like 1/M (ratio 10 +- 1 % between M = 1e6 and 1e7 kg/m)."""
    towed = Spec.model_validate({**wave_spec().model_dump(), "motion": {"type": "towed", "speed": 0.8}})
    f_towed, h0 = linear.swimmer_forces(towed, 0.8)
    assert h0 == 0
    dh, dt = [], []
    for mass in (1e6, 1e7):
        f, h = linear.swimmer_forces(wave_spec(mass=mass), 0.8)
        dh.append(abs(h))
        dt.append(abs(f.thrust_pressure - f_towed.thrust_pressure))
    assert dh[0] / dh[1] == pytest.approx(10.0, rel=0.01)
    assert dt[0] / dt[1] == pytest.approx(10.0, rel=0.01)


# --- the result contract ------------------------------------------------------------------------------


def test_result_has_the_contract_fields():
    r = linear.linear_result(wave_spec(cp=0.01))
    assert set(RESULT_FIELDS) <= set(r.document())
    assert r.periods == 0 and r.residual == 0.0 and r.failure is None and r.converged
    assert r.St == pytest.approx(1.0 * 0.2 / r.U, rel=1e-14)
    assert r.Re == pytest.approx(r.U * 1.0 / 1e-6, rel=1e-14)
    assert r.Sw == pytest.approx(2 * math.pi * 0.2 / 1e-6, rel=1e-14)
    assert isinstance(r, CaseResult) and CaseResult.model_validate(r.document()) == r
    towed = Spec.model_validate({**wave_spec().model_dump(), "motion": {"type": "towed", "speed": 1.2}})
    rt = linear.linear_result(towed)
    assert set(TOWED_FIELDS) <= set(rt.document()) and rt.U == 1.2
    assert rt.thrust_coefficient == pytest.approx(rt.thrust / (0.5 * RHO * 1.44), rel=1e-14)


def test_specs_without_a_self_propelled_state_give_a_reason():
    """Zero amplitude, and a heaving plate without suction (zero mean thrust), cannot self-propel;
    a towed speed of 0 is outside linear theory: converged False with the reason, no exception."""
    zero = linear.linear_result(wave_spec(a_star=0.0))
    heave = Spec.model_validate({"gait": {"type": "heave_pitch", "heave": 0.01, "pitch": 0.0}})
    still = Spec.model_validate({"motion": {"type": "towed", "speed": 0.0}})
    for r in (zero, linear.linear_result(heave), linear.linear_result(still)):
        assert r.converged is False and r.failure and r.U is None
    with pytest.raises(ValueError, match="no self-propelled state"):
        linear.p_limit(heave)


def test_answers_well_under_a_tenth_of_a_second():
    spec = wave_spec(cp=0.03)
    linear.linear_result(spec)  # tables cached
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        linear.linear_result(spec)
        best = min(best, time.perf_counter() - t0)
    assert best < 0.1
