r"""Exact small-amplitude (linear) theory of a thin swimming plate: an independent solver.

Nothing here is shared with the time-stepping panel method (kernels, panels, simulation): the spec
is only read. The method is the acceleration-potential solution of linearised unsteady thin-aerofoil
theory for an arbitrary lateral deflection (the Kuessner-Schwarz form of the theory of oscillating
deformable aerofoils, the route of T. Y. Wu, "Swimming of a waving plate", J. Fluid Mech. 10, 1961),
with the deflection expanded in Chebyshev polynomials.
All formulas below are derived for this module; they are what the code computes.

Frame and conventions
---------------------
Chord coordinate x = 2 s / L - 1 in [-1, 1], from the head (s = 0, x = -1) to the tail (s = L,
x = +1); semichord b = L / 2. Relative to the body the fluid streams along +x at speed U (the body
moves along -x relative to the fluid, head leading); the project's swimming direction is -x here.
Lateral y is the same axis as the project's y (up). Glauert angle: x = -cos(theta), theta = 0 at the
head, pi at the tail. Time dependence y(s, t) = Re[H(s) e^{i omega t}] (H complex, m); every complex
amplitude below uses that convention. Reduced frequency k = omega b / U; sigma = omega L / U = 2 k.
Mean of a product: <Re[X e^{i w t}] Re[Y e^{i w t}]> = Re(X conj(Y)) / 2. (theory.py writes
x(t) = Im[X e^{i omega t}]; a linear relation between amplitudes is the same in both conventions.)
Sheet strength gamma = u_above - u_below (clockwise circulation positive); potential jump
[phi] = phi_above - phi_below, gamma = d[phi]/dx_phys, x_phys = b (x + 1) = s.

Kinematics. No penetration, linearised: the fluid's normal velocity on the sheet is the sheet's,

    w(x) = i omega H + (U / b) dH/dx                                       (m/s)

Pressure. With the pressure jump Delta p = p_below - p_above (positive pushes the sheet up) and
D = Delta p / rho, the acceleration potential -p/rho is harmonic, jumps by D across the plate only
(Delta p = 0 in the wake), and (d/dt + U d/dx) v = d(-p/rho)/dy on y = 0. Integrating that along
y = 0 from upstream and asking w to be the upwash on the plate gives, for

    w(theta) = w_0 + sum_{n>=1} w_n cos(n theta),

    D(theta) = 2 U [P_0 cot(theta/2) + sum_{m>=1} P_m sin(m theta)],
    P_m = w_m + (i k / 2m) (w_{m+1} - w~_{m-1}),    w~_0 = 2 w_0, w~_j = w_j (j >= 1),
    P_0 = -C(k) w_0 - (1 - C(k)) w_1 / 2,

with Theodorsen's function C(k) = K_1(ik) / (K_0(ik) + K_1(ik)) (= H1/(H1 + i H0), Hankel functions
of the 2nd kind). P_0 comes from the condition that w contain no free wave e^{-ik(x+1)}: its
upstream integrals telescope to K_0(ik) and K_1(ik). The Kutta condition (D = 0 at the tail) holds
term by term. For a deflection of Chebyshev degree N, w has degree N and D has N + 2 terms: exact.
H(s) is represented by its Chebyshev interpolant of degree ``modes`` (Chebyshev-Gauss points), so
every output converges geometrically in ``modes`` for a smooth H (the wave is entire).

Integrals. For g(theta) = sum g_n cos(n theta) (g_n: its cos-coefficients; T_n(x) = (-1)^n cos n theta)

    int_{-1}^{1} D g dx = 2 U I[g],
    I[g] = P_0 (pi g_0 + pi g_1 / 2) + (pi/4) sum_{m>=1} P_m (g~_{m-1} - g_{m+1}),

exactly (orthogonality of sin m theta sin j theta on [0, pi]).

Outputs (per unit span)
    lateral force (along +y, N/m):  F_y = b int D rho dx = pi rho U b (2 P_0 + P_1)
    moment about mid-chord (N m/m, counter-clockwise in the project's frame, where the head is at +x:
        nose-up positive):  M = -rho b^2 int x D dx = (pi/2) rho U b^2 (2 P_0 + P_2)
    pressure thrust (along the swimming direction, N/m): the x-component of the normal force
        Delta p (-dy/dx_phys, 1) on the sheet, period-averaged:
        T_p = < int Delta p (dy/dx_phys) dx_phys > = rho U Re I[conj(dH/dx)]
    leading-edge suction: near the head gamma = D / (rho U) + O(1) ~ 2 C_s / sqrt(r) (r = distance from
        the head, C_s = P_0 sqrt(2 b)); the instantaneous suction pi rho C_s(t)^2 pulls along the
        swimming direction; its mean is  S = pi rho b |P_0|^2
    power the body delivers to the fluid (W/m), against the lateral pressure force:
        P = -< int Delta p (dy/dt) dx_phys > = -rho U b Re I[conj(i omega H)]
    bound circulation (clockwise positive, m^2/s): Kelvin with a wake convected at U,
        Gamma = Gamma_q e^{-ik} / (i k (K_0(ik) + K_1(ik))),  Gamma_q = pi b (w_1 - 2 w_0)
    energy shed into the wake (W/m): the far wake is a sheet whose potential jump has amplitude Gamma
        and wavenumber omega / U; its kinetic energy per length, rho omega |Gamma|^2 / (8 U), is left
        behind at speed U:  E = rho omega |Gamma|^2 / 8
    energy balance (exact, a check of the whole chain): P = U (T_p + S) + E.

Swimmer (the gait of this project)
    y(s, t) = 0.5 A (s/L + eps)/(1 + eps) sin(2 pi s / lambda - omega t)
    -> H_gait(s) = 0.5 A (s/L + eps)/(1 + eps) i exp(-2 pi i s / lambda)
placed relative to its reference point: ``centroid`` (default): H_rel = H_gait - (1/L) int H_gait ds,
Newton on the centre of mass; ``midpoint``: H_rel = H_gait - H_gait(L/2), Newton on that spine point.
Recoil: a rigid lateral translation h of the reference point, H = H_rel + h, yaw fixed, with
M (i omega)^2 h = F_y[H_rel] + h F_y[1] (F_y linear), solved exactly:

    h = -F_y[H_rel] / (M omega^2 + F_y[1]).

A towed swimmer has no recoil (the panel method holds its lateral position too), nor has a
heave/pitch plate (its heave is prescribed). Heave/pitch gait: H = -i [h0 + (pivot L - s) p0 e^{i phi}]
(h0 sin(omega t) and p0 sin(omega t + phi), nose-up positive, linearised).

Self-propulsion. Mean thrust T = T_p (+ S with ``numerics.leading_edge_suction``) is exactly quadratic
in the amplitude: T = rho U^2 L A*^2 tau(sigma). Without drag the swimmer settles where T(sigma*) = 0
(the zero approached from sigma = infinity, i.e. from rest), so St / A* = f L / U = sigma* / (2 pi):
that is :func:`p_limit`. With the parasitic drag
F_D = 0.5 rho (2L) U^2 (C_P + (4/3) alpha / sqrt(U L / nu)), U solves T(U) = F_D(U) (the smallest
root, the one a swimmer starting from rest reaches).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.optimize import brentq
from scipy.special import kv

from .drag import drag_on
from .gaits import gait_from_spec
from .results import CaseResult
from .schema import Spec
from .theory import theodorsen

MODES = 32  # Chebyshev degree of H: the wave gait is resolved to round-off from about 20
# Scan of sigma = omega L / U from a nearly resting swimmer down to a very fast one: the first sign
# change of T - F_D (from rest) brackets the self-propelled speed.
SIGMA_SCAN = np.geomspace(1e4, 1e-2, 241)
# |T| below this share of rho omega^2 A^2 L over the whole scan counts as no thrust at all (the
# pressure thrust of pure heave is zero to round-off).
NO_THRUST = 1e-12


@dataclass(frozen=True)
class _Tables:
    """What depends only on the mode count N: Chebyshev-Gauss points x_j, the analysis matrix
    (values at x_j -> T_n coefficients), d/dx in coefficient space, the (-1)^n of T_n = (-1)^n cos n
    theta, and the rows that give the chord mean and the value at mid-chord."""

    nodes: np.ndarray
    analysis: np.ndarray
    derivative: np.ndarray
    sign: np.ndarray
    mean: np.ndarray
    middle: np.ndarray


@lru_cache(maxsize=16)
def _tables(modes: int) -> _Tables:
    n = modes + 1
    j = np.arange(n)
    t = np.pi * (j + 0.5) / n
    nodes = np.cos(t)
    analysis = (2.0 / n) * np.cos(np.outer(j, t))
    analysis[0] *= 0.5
    derivative = np.zeros((n, n))
    for col in range(n):
        e = np.zeros(n)
        e[col] = 1.0
        d = np.polynomial.chebyshev.chebder(e)
        derivative[: d.size, col] = d
    sign = (-1.0) ** j
    # (1/2) int_{-1}^{1} T_n dx = 1 / (1 - n^2) for even n, 0 for odd n.
    jf = j.astype(float)
    mean = np.zeros(n)
    mean[::2] = 1.0 / (1.0 - jf[::2] ** 2)
    middle = np.cos(0.5 * np.pi * j)
    middle[np.abs(middle) < 0.5] = 0.0
    for a in (analysis, derivative, mean, middle):
        a.setflags(write=False)
    return _Tables(nodes, analysis, derivative, sign, mean, middle)


def chebyshev_coefficients(
    shape: Callable[[np.ndarray], np.ndarray], length: float, modes: int = MODES
) -> np.ndarray:
    """Chebyshev coefficients c_n (m) of H(s) = sum c_n T_n(2 s / L - 1), interpolated at the
    modes + 1 Chebyshev-Gauss points. ``shape`` maps arc lengths s (m, array) to complex H (m)."""
    if modes < 2:
        raise ValueError(f"modes = {modes}; allowed range is modes >= 2")
    tab = _tables(modes)
    s = 0.5 * length * (tab.nodes + 1.0)
    values = np.broadcast_to(np.asarray(shape(s), dtype=complex), s.shape)  # a constant H may be a scalar
    return tab.analysis @ values


@dataclass(frozen=True)
class PlateForces:
    """Linear forces on a deflected plate (per unit span; see the module docstring for signs).

    lateral_force, moment: complex amplitudes (N/m, N m/m; Re[X e^{i omega t}]); thrust_pressure,
    suction, power, wake_energy_flux: period means (N/m, N/m, W/m, W/m); bound_circulation: complex
    amplitude (m^2/s, clockwise positive); leading_edge: P_0 (m/s), the head's singular coefficient.
    """

    lateral_force: complex
    moment: complex
    thrust_pressure: float
    suction: float
    power: float
    wake_energy_flux: float
    bound_circulation: complex
    leading_edge: complex

    @property
    def thrust(self) -> float:
        """Mean thrust with suction, T_p + S (N/m)."""
        return self.thrust_pressure + self.suction


def _upwash(c: np.ndarray, speed: np.ndarray, omega: float, b: float, tab: _Tables) -> np.ndarray:
    """cos-coefficients w_n (m/s) of w = i omega H + (U/b) dH/dx, one row per speed."""
    cx = tab.derivative @ c
    return tab.sign * (1j * omega * c[None, :] + (speed / b)[:, None] * cx[None, :])


def _pressure_modes(w: np.ndarray, k: np.ndarray, ck: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P_0, [P_1 .. P_{n+1}]) of D = 2U [P_0 cot(theta/2) + sum P_m sin m theta] from w (rows)."""
    rows, n = w.shape
    wp = np.zeros((rows, n + 3), dtype=complex)
    wp[:, :n] = w
    wt = wp[:, : n + 1].copy()
    wt[:, 0] *= 2.0
    m = np.arange(1, n + 2)
    p = wp[:, 1 : n + 2] + (0.5j * k[:, None] / m) * (wp[:, 2 : n + 3] - wt)
    p0 = -ck * w[:, 0] - (1.0 - ck) * 0.5 * w[:, 1]
    return p0, p


def _integral(p0: np.ndarray, p: np.ndarray, g: np.ndarray) -> np.ndarray:
    """I[g] = P_0 (pi g_0 + pi g_1 / 2) + (pi/4) sum_m P_m (g~_{m-1} - g_{m+1}); g: cos-coefficients
    (one row per speed, or one row for all)."""
    g = np.atleast_2d(g)
    rows = max(g.shape[0], p.shape[0])
    n = p.shape[1]  # P_1 .. P_n
    gp = np.zeros((g.shape[0], n + 2), dtype=complex)
    gp[:, : min(g.shape[1], n + 2)] = g[:, : n + 2]
    gt = gp[:, :n].copy()
    gt[:, 0] *= 2.0
    out = p0 * (np.pi * gp[:, 0] + 0.5 * np.pi * gp[:, 1])
    out = out + 0.25 * np.pi * np.sum(p * (gt - gp[:, 2 : n + 2]), axis=1)
    return np.broadcast_to(out, (rows,))


@dataclass(frozen=True)
class _Solution:
    """Vectorised over speeds: the modes and the forces of one total deflection per speed."""

    p0: np.ndarray
    p: np.ndarray
    w: np.ndarray
    c: np.ndarray  # T-coefficients of the total deflection H (rows)
    k: np.ndarray
    bessel: np.ndarray  # K_0(ik) + K_1(ik)


def _solve(
    c_rel: np.ndarray,
    speed: np.ndarray,
    omega: float,
    length: float,
    density: float,
    mass: float | None,
    tab: _Tables,
) -> _Solution:
    """Modes of H = H_rel + h (h from Newton when ``mass`` is given, else h = 0), per speed."""
    b = 0.5 * length
    k = omega * b / speed
    ck = np.asarray(theodorsen(k))
    k0, k1 = kv(0, 1j * k), kv(1, 1j * k)
    w = _upwash(c_rel, speed, omega, b, tab)
    p0, p = _pressure_modes(w, k, ck)
    c = np.broadcast_to(c_rel, (speed.size, c_rel.size)).astype(complex)
    if mass is not None:
        e0 = np.zeros_like(c_rel)
        e0[0] = 1.0
        w1 = _upwash(e0, speed, omega, b, tab)
        q0, q = _pressure_modes(w1, k, ck)
        f_rel = math.pi * density * speed * b * (2.0 * p0 + p[:, 0])
        f_one = math.pi * density * speed * b * (2.0 * q0 + q[:, 0])
        h = -f_rel / (mass * omega * omega + f_one)
        p0, p, w = p0 + h * q0, p + h[:, None] * q, w + h[:, None] * w1
        c = c.copy()
        c[:, 0] += h
    return _Solution(p0, p, w, c, k, k0 + k1)


def _forces(
    sol: _Solution, speed: np.ndarray, omega: float, length: float, density: float, tab: _Tables
) -> tuple[np.ndarray, ...]:
    """Arrays of the PlateForces fields (in their order), one entry per speed."""
    b = 0.5 * length
    rho, U = density, speed
    lateral = math.pi * rho * U * b * (2.0 * sol.p0 + sol.p[:, 0])
    moment = 0.5 * math.pi * rho * U * b * b * (2.0 * sol.p0 + sol.p[:, 1])
    slope = np.conj((sol.c @ tab.derivative.T) * tab.sign)
    thrust_p = rho * U * np.real(_integral(sol.p0, sol.p, slope))
    suction = math.pi * rho * b * np.abs(sol.p0) ** 2
    velocity = np.conj(1j * omega * sol.c * tab.sign)
    power = -rho * U * b * np.real(_integral(sol.p0, sol.p, velocity))
    gamma_q = math.pi * b * (sol.w[:, 1] - 2.0 * sol.w[:, 0])
    gamma = gamma_q * np.exp(-1j * sol.k) / (1j * sol.k * sol.bessel)
    wake = rho * omega * np.abs(gamma) ** 2 / 8.0
    return lateral, moment, thrust_p, suction, power, wake, gamma, sol.p0


def plate_forces(
    shape: Callable[[np.ndarray], np.ndarray] | np.ndarray,
    speed: float,
    omega: float,
    density: float,
    length: float,
    modes: int = MODES,
) -> PlateForces:
    """Linear forces on a plate of chord ``length`` (m) with lateral deflection Re[H(s) e^{i omega t}].

    ``shape``: H(s) as a function of arc length s in [0, L] (m -> complex m), interpolated with
    ``modes``, or its Chebyshev coefficients (as :func:`chebyshev_coefficients` returns; their number
    sets the modes). ``speed`` U > 0 (m/s): the fluid
    streams from head to tail; ``omega`` > 0 (rad/s); ``density`` (kg/m^3). No recoil: H is the whole
    deflection. See the module docstring for every formula and sign.
    """
    if not (speed > 0.0 and math.isfinite(speed)):
        raise ValueError(f"speed = {speed!r} m/s; linear theory needs 0 < speed < inf")
    if not (omega > 0.0 and math.isfinite(omega)):
        raise ValueError(f"omega = {omega!r} rad/s; allowed range is 0 < omega < inf")
    c = chebyshev_coefficients(shape, length, modes) if callable(shape) else np.asarray(shape, dtype=complex)
    tab = _tables(c.size - 1)
    U = np.array([float(speed)])
    sol = _solve(c, U, omega, length, density, None, tab)
    return _first(_forces(sol, U, omega, length, density, tab))


def pressure_jump(
    shape: Callable[[np.ndarray], np.ndarray] | np.ndarray,
    speed: float,
    omega: float,
    density: float,
    length: float,
    s: np.ndarray,
    modes: int = MODES,
) -> np.ndarray:
    """Complex amplitude (Pa) of Delta p = p_below - p_above at arc lengths 0 < s <= L (m).

    Delta p = 2 rho U [P_0 cot(theta/2) + sum_m P_m sin(m theta)], x = 2 s / L - 1 = -cos(theta):
    singular like s^(-1/2) at the head, zero at the tail (Kutta). ``shape`` as in :func:`plate_forces`.
    """
    c = (
        np.asarray(shape, dtype=complex)
        if not callable(shape)
        else chebyshev_coefficients(shape, length, modes)
    )
    tab = _tables(c.size - 1)
    sol = _solve(c, np.array([float(speed)]), omega, length, density, None, tab)
    theta = np.arccos(np.clip(1.0 - 2.0 * np.asarray(s, dtype=float) / length, -1.0, 1.0))
    m = np.arange(1, sol.p.shape[1] + 1)
    series = np.sin(np.multiply.outer(theta, m)) @ sol.p[0]
    return 2.0 * density * speed * (sol.p0[0] / np.tan(0.5 * theta) + series)


def _first(f: tuple[np.ndarray, ...]) -> PlateForces:
    """The PlateForces of the first speed of a _forces tuple."""
    lateral, moment, thrust_p, suction, power, wake, gamma, p0 = (a[0] for a in f)
    return PlateForces(
        complex(lateral),
        complex(moment),
        float(thrust_p),
        float(suction),
        float(power),
        float(wake),
        complex(gamma),
        complex(p0),
    )


# --- the swimmer of a spec -------------------------------------------------------------------------


def _spec(spec: Spec | dict) -> Spec:
    return spec if isinstance(spec, Spec) else Spec.model_validate(spec)


def gait_coefficients(spec: Spec, modes: int = MODES) -> np.ndarray:
    """Chebyshev coefficients (m) of the gait's deflection relative to its reference point, no recoil.

    Wave: H_gait minus its chord mean (``body.com = "centroid"``) or minus H_gait(L/2) (``"midpoint"``).
    Heave/pitch: -i [h0 + (pivot L - s) p0 e^{i phase}], angles in radians.
    """
    g, L = spec.gait, spec.body.length
    tab = _tables(modes)
    if g.type == "wave":
        lam = g.wavelength if g.wavelength is not None else L
        amp, eps = g.amplitude, g.epsilon

        def shape(s: np.ndarray) -> np.ndarray:
            return 0.5 * amp * (s / L + eps) / (1.0 + eps) * 1j * np.exp(-2j * np.pi * s / lam)

        c = chebyshev_coefficients(shape, L, modes)
        ref = tab.mean @ c if spec.body.com == "centroid" else tab.middle @ c
        c[0] -= ref
        return c
    pitch = math.radians(g.pitch) * complex(math.cos(math.radians(g.phase)), math.sin(math.radians(g.phase)))

    def plate(s: np.ndarray) -> np.ndarray:
        return -1j * (g.heave + (g.pivot * L - s) * pitch)

    return chebyshev_coefficients(plate, L, modes)


def _lateral_free(spec: Spec) -> bool:
    # The panel method's choice: only a free travelling-wave swimmer recoils laterally.
    return spec.gait.type == "wave" and spec.motion.type == "free"


def swimmer_forces(spec: Spec | dict, speed: float, modes: int = MODES) -> tuple[PlateForces, complex]:
    """Forces on the spec's swimmer at forward speed ``speed`` (m/s), and its recoil amplitude h (m).

    The deflection is the gait relative to its reference point plus, for a free wave swimmer, the
    lateral recoil h from M (i omega)^2 h = F_y (solved exactly); h = 0 otherwise.
    """
    spec = _spec(spec)
    if not (speed > 0.0 and math.isfinite(speed)):
        raise ValueError(f"speed = {speed!r} m/s; linear theory needs 0 < speed < inf")
    c_rel = gait_coefficients(spec, modes)
    tab = _tables(modes)
    omega = 2.0 * math.pi * spec.gait.frequency
    mass = spec.body.mass if _lateral_free(spec) else None
    U = np.array([float(speed)])
    sol = _solve(c_rel, U, omega, spec.body.length, spec.fluid.density, mass, tab)
    forces = _first(_forces(sol, U, omega, spec.body.length, spec.fluid.density, tab))
    return forces, complex(sol.c[0, 0] - c_rel[0])


def _thrust_function(spec: Spec, modes: int = MODES) -> Callable[[np.ndarray | float], np.ndarray]:
    """U (array, m/s) -> mean thrust T (N/m) along the swimming direction, per the spec's force."""
    c_rel = gait_coefficients(spec, modes)
    tab = _tables(modes)
    omega = 2.0 * math.pi * spec.gait.frequency
    mass = spec.body.mass if _lateral_free(spec) else None
    L, rho = spec.body.length, spec.fluid.density
    suction = spec.numerics.leading_edge_suction

    def thrust(speeds: np.ndarray | float) -> np.ndarray:
        U = np.atleast_1d(np.asarray(speeds, dtype=float))
        f = _forces(_solve(c_rel, U, omega, L, rho, mass, tab), U, omega, L, rho, tab)
        return f[2] + f[3] if suction else f[2]

    return thrust


def _drag(spec: Spec, speed: np.ndarray | float) -> np.ndarray:
    """The parasitic drag's magnitude (N/m, opposing motion, U >= 0): drag.drag_on, sign flipped."""
    return -np.asarray(drag_on(spec, np.asarray(speed, dtype=float))[0])


def tail_amplitude(spec: Spec) -> float:
    """A (m): the peak-to-peak tail excursion of the spec's gait (gaits.Gait.tail_excursion), the A
    of St = f A / U that the panel method's results use too."""
    return gait_from_spec(spec).tail_excursion()


def _first_crossing(values: np.ndarray) -> int | None:
    """Index i of the first change from > 0 (at i) to <= 0 (at i + 1), or None."""
    down = np.nonzero((values[:-1] > 0.0) & (values[1:] <= 0.0))[0]
    return int(down[0]) if down.size else None


def _root(fun: Callable[[float], float], a: float, b: float) -> float:
    """Brent's root of fun in [a, b] to round-off (relative 1e-15)."""
    xtol = 1e-15 * max(abs(a), abs(b))
    return float(brentq(fun, a, b, xtol=xtol, rtol=4 * np.finfo(float).eps, maxiter=200))


def p_limit(spec: Spec | dict, modes: int = MODES) -> float:
    """St / A* as A* -> 0 without drag: sigma* / (2 pi), T(sigma*) = 0 (the zero reached from rest).

    Depends on the gait shape (eps, lambda / L), the reference point, M / (rho L^2) and the force
    (``numerics.leading_edge_suction``), not on A, f or L separately. ValueError when the mean thrust
    never changes sign from positive over sigma in [1e-2, 1e4] (no self-propelled state).
    """
    spec = _unit_amplitude(_spec(spec))
    thrust = _thrust_function(spec, modes)
    omega, L = 2.0 * math.pi * spec.gait.frequency, spec.body.length
    i = _first_crossing(_clean(thrust(omega * L / SIGMA_SCAN), spec))
    if i is None:
        raise ValueError(
            "the mean thrust never turns from positive to negative for sigma = omega L / U in "
            f"[{SIGMA_SCAN[-1]:g}, {SIGMA_SCAN[0]:g}]: no self-propelled state without drag"
        )
    sigma = _root(lambda s: float(thrust(omega * L / s)[0]), SIGMA_SCAN[i + 1], SIGMA_SCAN[i])
    return sigma / (2.0 * math.pi)


def _unit_amplitude(spec: Spec) -> Spec:
    """The spec itself, or with A* = 0.01 when its amplitude is 0 (T ~ A^2: its zeros do not depend
    on A)."""
    if tail_amplitude(spec) > 0.0:
        return spec
    field = "amplitude" if spec.gait.type == "wave" else "heave"
    gait = spec.gait.model_copy(update={field: 0.01 * spec.body.length})
    return spec.model_copy(update={"gait": gait})


def _clean(t: np.ndarray, spec: Spec) -> np.ndarray:
    """Thrust values with round-off zeros (|T| < NO_THRUST rho omega^2 A^2 L) set to 0."""
    omega = 2.0 * math.pi * spec.gait.frequency
    scale = spec.fluid.density * omega * omega * tail_amplitude(spec) ** 2 * spec.body.length
    out = np.array(t, dtype=float)
    out[np.abs(out) < NO_THRUST * scale] = 0.0
    return out


def linear_result(spec: Spec | dict, modes: int = MODES) -> CaseResult:
    """The steady state in the small-amplitude limit, as the panel method's result (results.CaseResult).

    Free: U solves T(U) = F_D(U) (thrust quadratic in the spec's amplitude), the root a swimmer
    reaches from rest; without drag U = 2 pi f L / sigma*. Towed: the forces at the given speed, with
    ``thrust_coefficient`` and ``lift_coefficient_amplitude`` (on 0.5 rho U^2 L) and
    ``moment_coefficient_amplitude`` and ``moment_coefficient_phase`` (on 0.5 rho U^2 L^2, about the
    gait's moment point: :func:`moment_about_moment_point`). Always
    ``periods = 0``, ``residual = 0.0`` and ``method = "linear"``; a spec without a self-propelled
    state (or a towed speed of 0) gives ``converged = False`` with the reason in ``failure``.
    ``power`` is P of the module docstring (the mean power against the lateral pressure force, the
    recoil's share included: it averages to zero), with its ``power_coefficient``,
    ``cost_of_transport`` and, towed, ``froude_efficiency`` (results.CaseResult.build).
    Extras: ``sigma``, ``thrust_pressure``, ``suction``, ``wake_energy_flux``,
    ``lateral_force_amplitude`` (N/m), ``V_amplitude`` (m/s, the reference point's lateral speed).
    """
    spec = _spec(spec)
    f = spec.gait.frequency
    omega = 2.0 * math.pi * f
    A = tail_amplitude(spec)

    def build(converged: bool, **fields: Any) -> CaseResult:
        return CaseResult.build(
            spec,
            frequency=f,
            amplitude=A,
            periods=0,
            residual=0.0,
            converged=converged,
            method="linear",
            **fields,
        )

    U: float | None
    if spec.motion.type == "towed":
        U = spec.motion.speed
        if U <= 0.0:
            return build(False, failure="towed speed 0: linear theory needs U > 0")
    else:
        U, failure = _free_speed(spec, modes)
        if U is None:
            return build(False, failure=failure)
    forces, h = swimmer_forces(spec, U, modes)
    towed = spec.motion.type == "towed"
    return build(
        True,
        U=U,
        thrust=forces.thrust if spec.numerics.leading_edge_suction else forces.thrust_pressure,
        drag=float(_drag(spec, U)),
        lift_amplitude=abs(forces.lateral_force),
        moment_harmonic=moment_about_moment_point(spec, forces) if towed else None,
        sigma=omega * spec.body.length / U,
        thrust_pressure=forces.thrust_pressure,
        suction=forces.suction,
        power=forces.power,
        wake_energy_flux=forces.wake_energy_flux,
        lateral_force_amplitude=abs(forces.lateral_force),
        V_amplitude=omega * abs(h),
    )


def moment_about_moment_point(spec: Spec, forces: PlateForces) -> complex:
    """The moment's complex amplitude X (N m/m, nose-up positive) about the gait's moment point, in
    the panel method's convention M = Im(X e^{i omega t}) (= Re(i X e^{i omega t}): X = i M_re):
    a plate's pivot, pivot L behind the head, M_p = M_mid + b (2 pivot - 1) F_y (the lateral force
    acting at mid-chord has the lever b (1 - 2 pivot) behind the pivot); a wave swimmer's reference
    point, at s = L/2 to first order, M_mid."""
    moment = forces.moment
    if spec.gait.type == "heave_pitch":
        moment += 0.5 * spec.body.length * (2.0 * spec.gait.pivot - 1.0) * forces.lateral_force
    return 1j * moment


def _free_speed(spec: Spec, modes: int) -> tuple[float | None, str | None]:
    """(U, None) at T(U) = F_D(U), or (None, reason)."""
    if tail_amplitude(spec) == 0.0:
        return None, "zero amplitude: the gait makes no thrust, so there is no self-propelled state"
    thrust = _thrust_function(spec, modes)
    omega, L = 2.0 * math.pi * spec.gait.frequency, spec.body.length
    U = omega * L / SIGMA_SCAN  # ascending speeds, from nearly at rest
    excess = _clean(thrust(U), spec) - _drag(spec, U)
    i = _first_crossing(excess)
    if excess[0] <= 0.0:
        return None, (
            f"no self-propelled state faster than U = {U[0]:.3g} m/s (sigma = {SIGMA_SCAN[0]:g}): there the "
            f"mean thrust {excess[0] + float(_drag(spec, U[0])):.3g} N/m does not exceed the drag"
        )
    if i is None:
        return None, (
            "no self-propelled state: thrust minus drag never turns negative for sigma = omega L / U in "
            f"[{SIGMA_SCAN[-1]:g}, {SIGMA_SCAN[0]:g}] (no drag balances the thrust at any of these speeds)"
        )

    def balance(u: float) -> float:
        return float(thrust(np.array([u]))[0] - _drag(spec, u))

    return _root(balance, U[i], U[i + 1]), None
