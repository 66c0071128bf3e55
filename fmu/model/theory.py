"""Exact results of linear thin-aerofoil theory, for the checks of the panel method.

Flat plate of chord c, semichord b = c/2, forward speed U, reduced frequency k = omega b / U.
Sign conventions are the project's: the plate swims toward +x, heave y is positive up, pitch is
nose-up positive, lift is the force along +y. Harmonic quantities are complex amplitudes X with
x(t) = Im(X exp(i omega t)), so heave h0 sin(omega t) has amplitude h0 and a pitch leading it by
phi has amplitude p0 exp(i phi).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import quad
from scipy.special import iv, kv


def theodorsen(k: float | np.ndarray) -> complex | np.ndarray:
    """Theodorsen's function C(k) for reduced frequency k > 0 (a number or an array, elementwise).

    C(k) = H1(k) / (H1(k) + i H0(k)) with Hankel functions of the second kind; computed in the
    equivalent form K_1(ik) / (K_0(ik) + K_1(ik)) of the modified Bessel functions (since
    K_n(ik) = -(pi/2) i^(n+1) H_n(k) of the 2nd kind), which takes arrays of k as linear theory needs.
    A complex number for a number, a complex array for an array.
    """
    z = 1j * np.asarray(k, dtype=float)
    k0, k1 = kv(0, z), kv(1, z)
    c = k1 / (k0 + k1)
    return complex(c) if np.ndim(c) == 0 else c


def theodorsen_lift(
    k: float, speed: float, chord: float, density: float, heave: float, pitch: complex, pivot: float
) -> complex:
    """Complex lift amplitude (N/m) of a plate heaving h0 sin(wt) and pitching Im(pitch e^{iwt}).

    Theodorsen (h positive down, pivot a semichords aft of mid-chord, a = 2 pivot - 1 for a pivot
    given as a chord fraction from the leading edge):
        L = pi rho b^2 (h'' + U a' - b a a'') + 2 pi rho U b C(k) [h' + U a + b (1/2 - a) a'].
    Our heave is positive up, so h_Theodorsen = -y.
    """
    b = 0.5 * chord
    w = 2.0 * k * speed / chord
    a = 2.0 * pivot - 1.0
    y = complex(heave)
    al = complex(pitch)
    h, hd, hdd = -y, -1j * w * y, w * w * y
    ad, add = 1j * w * al, -w * w * al
    non_circ = math.pi * density * b * b * (hdd + speed * ad - b * a * add)
    circ = 2.0 * math.pi * density * speed * b * theodorsen(k) * (hd + speed * al + b * (0.5 - a) * ad)
    del h
    return complex(non_circ + circ)


def theodorsen_moment(
    k: float, speed: float, chord: float, density: float, heave: float, pitch: complex, pivot: float
) -> complex:
    """Complex amplitude (N m/m, nose-up positive) of the moment about the pivot of a plate heaving
    h0 sin(wt) and pitching Im(pitch e^{iwt}) about it (the arguments of :func:`theodorsen_lift`).

    Theodorsen (h positive down, pivot a semichords aft of mid-chord, a = 2 pivot - 1):
        M = pi rho b^2 [b a h'' - U b (1/2 - a) a' - b^2 (1/8 + a^2) a'']
            + 2 pi rho U b^2 (a + 1/2) C(k) [h' + U a + b (1/2 - a) a'],
    the non-circulatory lift of the heave acting at mid-chord, the circulatory lift at the quarter
    chord. Our heave is positive up, so h_Theodorsen = -y.
    """
    b = 0.5 * chord
    w = 2.0 * k * speed / chord
    a = 2.0 * pivot - 1.0
    y = complex(heave)
    al = complex(pitch)
    hd, hdd = -1j * w * y, w * w * y
    ad, add = 1j * w * al, -w * w * al
    non_circ = (
        math.pi * density * b * b * (b * a * hdd - speed * b * (0.5 - a) * ad - b * b * (0.125 + a * a) * add)
    )
    circ = 2.0 * math.pi * density * speed * b * b * (a + 0.5) * theodorsen(k)
    return complex(non_circ + circ * (hd + speed * al + b * (0.5 - a) * ad))


def garrick_heave_thrust_coefficient(k: float, heave_over_semichord: float) -> float:
    """Garrick: mean thrust coefficient (on 0.5 rho U^2 c, suction included) of pure heave.

    C_T = pi k^2 (h0/b)^2 (F^2 + G^2), C(k) = F + i G.
    """
    c = complex(theodorsen(k))
    return math.pi * k * k * heave_over_semichord**2 * (c.real**2 + c.imag**2)


def wagner(s: float | np.ndarray) -> float | np.ndarray:
    """Wagner's function phi(s), s = 2 U t / c (exact, from its Laplace-integral representation).

    phi(s) = 1 - int_0^inf exp(-x s) / (x^2 [(K1 - K0)^2 + pi^2 (I1 + I0)^2]) dx.
    """

    def density(x: float) -> float:
        k0, k1, i0, i1 = kv(0, x), kv(1, x), iv(0, x), iv(1, x)
        return 1.0 / (x * x * ((k1 - k0) ** 2 + math.pi**2 * (i1 + i0) ** 2))

    def one(si: float) -> float:
        # The integrand's exp(x) growth of I0, I1 makes it underflow harmlessly beyond x ~ 50.
        val, _ = quad(lambda x: math.exp(-x * si) * density(x), 0.0, 60.0, limit=400)
        return 1.0 - val

    if np.ndim(s) == 0:
        return one(float(s))
    return np.array([one(float(si)) for si in np.ravel(s)]).reshape(np.shape(s))


def wagner_jones(s: float | np.ndarray) -> float | np.ndarray:
    """R. T. Jones's fit to Wagner's function: 1 - 0.165 exp(-0.0455 s) - 0.335 exp(-0.3 s)."""
    return 1.0 - 0.165 * np.exp(-0.0455 * s) - 0.335 * np.exp(-0.3 * s)


def added_mass_normal(chord: float, density: float) -> float:
    """Added mass of a flat plate moving normal to itself, per span: rho pi c^2 / 4."""
    return density * math.pi * chord * chord / 4.0
