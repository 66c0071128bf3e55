"""Point vortices and vortex segments: the Biot-Savart sums, the hot loops of the panel method.

A point vortex of circulation Gamma (counter-clockwise positive) at z_s induces at z the velocity

    (u, v) = Gamma / (2 pi) * (-(y - y_s), x - x_s) / (|z - z_s|^2 + delta^2)

delta = 0 is the exact kernel, used for every velocity at the body's collocation points (the wake
included: a wake vortex is never at a collocation point); delta > 0 is the Krasny desingularisation,
used for every velocity felt by wake vortices (from the body and from each other). How the kernels
are compiled, and why every sum has a fixed order: :mod:`.jit`.
"""

from __future__ import annotations

import numpy as np

from .jit import INV_2PI, kernel

TARGET_BLOCK = 256  # targets whose running sums stay in the L1 cache while the sources stream past
MULTIPOLE_TERMS = 12


@kernel
def add_induced_velocity(tx, ty, sx, sy, sg, delta2, out_u, out_v):  # pragma: no cover - jitted
    """out_(u,v)[i] += sum_j sg[j] K(t_i - s_j; delta): velocity at targets t from vortices s.

    Each target's sum runs over the sources in index order (j = 0, 1, ...), the same order in every
    process and for every memory layout; the innermost loop runs over a block of targets and
    vectorises without reordering a sum (see the module docstring).
    """
    _add_velocity(tx, ty, sx, sy, sg, (delta2, 0.0), out_u, out_v)


@kernel
def add_capped_velocity(tx, ty, sx, sy, sg, r2min, out_u, out_v):  # pragma: no cover - jitted
    """As :func:`add_induced_velocity` with the exact kernel outside a radius sqrt(r2min) of each
    source and a solid-body (Rankine) core inside it: |z - z_s|^2 in the denominator replaced by
    max(|z - z_s|^2, r2min). The same bits as the exact kernel for every target outside the cores."""
    _add_velocity(tx, ty, sx, sy, sg, (0.0, r2min), out_u, out_v)


@kernel
def _add_velocity(tx, ty, sx, sy, sg, core, out_u, out_v):  # pragma: no cover - jitted
    """The sums of the two kernels above; core = (delta^2, r2min), denominator max(r^2, r2min) + delta^2."""
    delta2, r2min = core
    nt = tx.shape[0]
    ns = sx.shape[0]
    u = np.empty(min(TARGET_BLOCK, nt))
    v = np.empty(min(TARGET_BLOCK, nt))
    for i0 in range(0, nt, TARGET_BLOCK):
        bx = tx[i0 : i0 + TARGET_BLOCK]
        by = ty[i0 : i0 + TARGET_BLOCK]
        m = bx.shape[0]
        bu = u[:m]
        bv = v[:m]
        bu[:] = 0.0
        bv[:] = 0.0
        for j in range(ns):
            xj = sx[j]
            yj = sy[j]
            gj = sg[j]
            for i in range(m):
                dx = bx[i] - xj
                dy = by[i] - yj
                w = gj / (max(dx * dx + dy * dy, r2min) + delta2)
                bu[i] = bu[i] - w * dy
                bv[i] = bv[i] + w * dx
        ou = out_u[i0 : i0 + TARGET_BLOCK]
        ov = out_v[i0 : i0 + TARGET_BLOCK]
        for i in range(m):
            ou[i] += bu[i] * INV_2PI
            ov[i] += bv[i] * INV_2PI


@kernel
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


@kernel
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


@kernel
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


@kernel
def segment_velocity(px, py, xa, ya, ex, ey, h):  # pragma: no cover - jitted
    """Velocity per unit circulation at points p of a uniform vortex segment from a along e, length h.

    u - i v = -i / (2 pi h e) ln((z - a) / (z - a - h e)); it tends to a point vortex far away.
    """
    n = px.shape[0]
    u = np.empty(n)
    v = np.empty(n)
    e = complex(ex, ey)
    za = complex(xa, ya)
    zb = za + h * e
    c = -1j * INV_2PI / (h * e)
    for i in range(n):
        z = complex(px[i], py[i])
        w = c * np.log((z - za) / (z - zb))
        u[i] = w.real
        v[i] = -w.imag
    return u, v


@kernel
def bound_vortex_force(bx, by, bu, bv, gamma, ext_u, ext_v):  # pragma: no cover - jitted
    """In-plane Kutta-Joukowski force on the body's node vortices, per unit density (m^3/s^2).

    Node b (b < n = gamma.shape[0], positions bx, by, velocities bu, bv) carries Gamma_b; the fluid
    moves there at w_b = ext_b + sum_(k != b) Gamma_k K(x_b - x_k) (exact kernel; ext: everything
    else, the wake). The force on a point vortex in a relative flow is rho Gamma (w_y, -w_x) with
    w = fluid - node velocity; its component along the node's unit tangent t_b (head to tail) is
    rho Gamma_b (w_b . n_b), n_b = z x t_b. Returns sum_b Gamma_b (w_b . n_b). t_b: panel 0's at the
    head, the mean of the two adjacent panels' elsewhere.
    """
    n = gamma.shape[0]
    total = 0.0
    for b in range(n):
        u = ext_u[b]
        v = ext_v[b]
        for k in range(n):
            if k != b:
                dx = bx[b] - bx[k]
                dy = by[b] - by[k]
                w = gamma[k] * INV_2PI / (dx * dx + dy * dy)
                u -= w * dy
                v += w * dx
        tx = bx[b + 1] - bx[b]
        ty = by[b + 1] - by[b]
        norm = np.sqrt(tx * tx + ty * ty)
        tx /= norm
        ty /= norm
        if b > 0:
            px = bx[b] - bx[b - 1]
            py = by[b] - by[b - 1]
            norm = np.sqrt(px * px + py * py)
            tx += px / norm
            ty += py / norm
            norm = np.sqrt(tx * tx + ty * ty)
            tx /= norm
            ty /= norm
        total += gamma[b] * ((v - bv[b]) * tx - (u - bu[b]) * ty)
    return total
