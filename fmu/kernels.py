"""Numba kernels for point-vortex (Biot-Savart) sums: the hot loops of the panel method.

A point vortex of circulation Gamma (counter-clockwise positive) at z_s induces at z the velocity

    u - i v = ... ;   (u, v) = Gamma / (2 pi) * (-(y - y_s), x - x_s) / (|z - z_s|^2 + delta^2)

delta = 0 is the exact kernel (body on collocation points, never coincident); delta > 0 is the
Krasny desingularisation used for every velocity felt by wake vortices and by the body from them.
fastmath and error_model="numpy" let the inner loop vectorise (see PITFALLS.md); cache=True keeps
the compiled code across processes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

INV_2PI = 1.0 / (2.0 * np.pi)
_JIT = dict(cache=True, fastmath=True, error_model="numpy", nogil=True)


@njit(**_JIT)
def add_induced_velocity(tx, ty, sx, sy, sg, delta2, out_u, out_v):  # pragma: no cover - jitted
    """out_(u,v)[i] += sum_j sg[j] K(t_i - s_j; delta): velocity at targets t from vortices s."""
    nt = tx.shape[0]
    ns = sx.shape[0]
    for i in range(nt):
        xi = tx[i]
        yi = ty[i]
        u = 0.0
        v = 0.0
        for j in range(ns):
            dx = xi - sx[j]
            dy = yi - sy[j]
            w = sg[j] / (dx * dx + dy * dy + delta2)
            u -= w * dy
            v += w * dx
        out_u[i] += u * INV_2PI
        out_v[i] += v * INV_2PI


@njit(**_JIT)
def influence(tx, ty, sx, sy, delta2):  # pragma: no cover - jitted
    """Velocity per unit circulation at targets t from each source s: arrays (nt, ns) for u and v."""
    nt = tx.shape[0]
    ns = sx.shape[0]
    ku = np.empty((nt, ns))
    kv = np.empty((nt, ns))
    for i in range(nt):
        for j in range(ns):
            dx = tx[i] - sx[j]
            dy = ty[i] - sy[j]
            w = INV_2PI / (dx * dx + dy * dy + delta2)
            ku[i, j] = -w * dy
            kv[i, j] = w * dx
    return ku, kv


MULTIPOLE_TERMS = 12


@njit(**_JIT)
def multipole_coefficients(x, y, g, xc, yc):  # pragma: no cover - jitted
    """a_m = sum_k Gamma_k (z_k - z_c)^m, m < MULTIPOLE_TERMS: a far-field summary of a cluster."""
    a = np.zeros(MULTIPOLE_TERMS, dtype=np.complex128)
    for k in range(x.shape[0]):
        d = complex(x[k] - xc, y[k] - yc)
        p = complex(g[k], 0.0)
        for m in range(MULTIPOLE_TERMS):
            a[m] += p
            p *= d
    return a


@njit(**_JIT)
def add_multipole_velocity(tx, ty, xc, yc, coef, out_u, out_v):  # pragma: no cover - jitted
    """out += velocity of clusters (centres xc, yc; coefficients coef[c, m]) at targets t.

    Complex velocity u - i v = (-i / 2 pi) sum_m a_m / (z - z_c)^(m+1), exact kernel, valid
    far outside each cluster (the far wake is at least wake_cutoff body lengths away).
    """
    for i in range(tx.shape[0]):
        w = 0.0 + 0.0j
        for c in range(xc.shape[0]):
            inv = 1.0 / complex(tx[i] - xc[c], ty[i] - yc[c])
            p = inv
            s = 0.0 + 0.0j
            for m in range(coef.shape[1]):
                s += coef[c, m] * p
                p *= inv
            w += s
        w *= -1j * INV_2PI
        out_u[i] += w.real
        out_v[i] -= w.imag
