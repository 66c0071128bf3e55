"""Numba kernels for point-vortex (Biot-Savart) sums: the hot loops of the panel method.

A point vortex of circulation Gamma (counter-clockwise positive) at z_s induces at z the velocity

    u - i v = ... ;   (u, v) = Gamma / (2 pi) * (-(y - y_s), x - x_s) / (|z - z_s|^2 + delta^2)

delta = 0 is the exact kernel, used for every velocity at the body's collocation points (the wake
included: a wake vortex is never at a collocation point); delta > 0 is the Krasny desingularisation,
used for every velocity felt by wake vortices (from the body and from each other).
Reproducible numbers. The same inputs give the same bits in every process on one machine (the CLI,
an embedded or external Dask worker, the service, an FMU host), whatever the memory layout:

- Every kernel is compiled with the value-preserving fast-math flags only (STRICT_FLAGS: no NaN or
  inf checks, signed zeros ignored, multiply-adds fused), never with reassociation. Reassociation
  lets LLVM vectorise a floating-point sum, and the order of that sum then depends on which version
  of a loop runs: the vectoriser guards a loop that stores into one array while reading another
  with run-time checks on their addresses (overlap, distance) and falls back to the scalar loop
  when they fail. Measured (stop 21): panel_solve's Kelvin sum, which stores the body circulations
  while summing them, gave a shed vortex differing in its last bit between two processes whose
  heaps differed, identical inputs otherwise, and sweeps on external Dask workers differed from the
  embedded cluster by ~1e-15 (5 tests failed on an AMD EPYC, AVX-512, machine).
- Without reassociation each vector lane does the scalar loop's operations in the scalar loop's
  order, so both versions give the same bits. The Biot-Savart sums, the hot loops, keep their speed
  by being written with the targets innermost (:func:`add_induced_velocity`): each target's sum runs
  over the sources in index order, and the loop over targets vectorises without reordering anything.

Across machines (AVX2 against AVX-512, AMD against Intel) the bits may still differ (glibc's libm
dispatches on the CPU); docs/MODEL.md states the measured spread. FLEXSWIM_FASTMATH=0 in the
environment compiles every kernel with no fast-math flag at all (and without the on-disk cache, so
no other build is reused), the reference for estimating that spread. error_model="numpy" drops
Python's division checks; cache=True keeps the compiled code across processes.
"""

from __future__ import annotations

import math
import os

import numpy as np
from numba import njit

INV_2PI = 1.0 / (2.0 * np.pi)
_DIGAMMA_HALF = -0.5772156649015329 - 2.0 * math.log(2.0)
_SHEET_START = math.exp(-0.5772156649015329) / 4.0  # exp(digamma(1/2))
FASTMATH = os.environ.get("FLEXSWIM_FASTMATH", "1") != "0"
# LLVM fast-math flags that change no result between a loop's vector and scalar versions: assume no
# NaN or inf operands, ignore the sign of zero, fuse a multiply and an add (the same fusion in both).
STRICT_FLAGS = frozenset({"nnan", "ninf", "nsz", "contract"})
_FLAGS = set(STRICT_FLAGS) if FASTMATH else False
_JIT = dict(cache=FASTMATH, fastmath=_FLAGS, error_model="numpy", nogil=True)


TARGET_BLOCK = 256  # targets whose running sums stay in the L1 cache while the sources stream past


@njit(**_JIT)
def add_induced_velocity(tx, ty, sx, sy, sg, delta2, out_u, out_v):  # pragma: no cover - jitted
    """out_(u,v)[i] += sum_j sg[j] K(t_i - s_j; delta): velocity at targets t from vortices s.

    Each target's sum runs over the sources in index order (j = 0, 1, ...), the same order in every
    process and for every memory layout; the innermost loop runs over a block of targets and
    vectorises without reordering a sum (see the module docstring).
    """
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
                w = gj / (dx * dx + dy * dy + delta2)
                bu[i] = bu[i] - w * dy
                bv[i] = bv[i] + w * dx
        ou = out_u[i0 : i0 + TARGET_BLOCK]
        ov = out_v[i0 : i0 + TARGET_BLOCK]
        for i in range(m):
            ou[i] += bu[i] * INV_2PI
            ov[i] += bv[i] * INV_2PI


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


@njit(**_JIT)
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


@njit(**_JIT)
def wave_shape(s_q, w_q, s_nodes, i_nodes, i_mid, amp, lam, eps, length, theta, omega, centroid):
    """Spine of the travelling wave relative to its reference point: x, y, u, v at the nodes.

    y = B (s/L + eps) sin(k s - theta), B = A / (2 (1 + eps)), k = 2 pi / lambda;
    x(s) - x(0) = -int_0^s sqrt(1 - y'^2) ds'; dx/dtheta = int_0^s y' y'_theta / sqrt(1 - y'^2).
    s_q, w_q: Gauss points and weights per break interval (rows); i_nodes / i_mid: indices of the
    nodes and of s = L/2 among the break points. Velocities are omega * d/dtheta.
    """
    B = 0.5 * amp / (1.0 + eps)
    k = 2.0 * np.pi / lam
    nb = s_q.shape[0]
    x_all = np.zeros(nb + 1)
    xt_all = np.zeros(nb + 1)
    xm = 0.0
    xtm = 0.0
    ym = 0.0
    ytm = 0.0
    for i in range(nb):
        ax = 0.0
        at = 0.0
        for j in range(s_q.shape[1]):
            s = s_q[i, j]
            ph = k * s - theta
            env = s / length + eps
            sn = np.sin(ph)
            cs = np.cos(ph)
            dy = B * (sn / length + env * k * cs)
            dyt = B * (-cs / length + env * k * sn)
            c = np.sqrt(1.0 - dy * dy)
            g = dy * dyt / c
            wq = w_q[i, j]
            ax -= c * wq
            at += g * wq
            if centroid:
                xm -= (length - s) * c * wq
                xtm += (length - s) * g * wq
                ym += B * env * sn * wq
                ytm -= B * env * cs * wq
        x_all[i + 1] = x_all[i] + ax
        xt_all[i + 1] = xt_all[i] + at
    if centroid:
        x_ref, xt_ref, y_ref, yt_ref = xm / length, xtm / length, ym / length, ytm / length
    else:
        s = 0.5 * length
        ph = k * s - theta
        env = s / length + eps
        x_ref, xt_ref = x_all[i_mid], xt_all[i_mid]
        y_ref, yt_ref = B * env * np.sin(ph), -B * env * np.cos(ph)
    n = s_nodes.shape[0]
    x = np.empty(n)
    y = np.empty(n)
    u = np.empty(n)
    v = np.empty(n)
    for m in range(n):
        s = s_nodes[m]
        ph = k * s - theta
        env = s / length + eps
        x[m] = x_all[i_nodes[m]] - x_ref
        y[m] = B * env * np.sin(ph) - y_ref
        u[m] = omega * (xt_all[i_nodes[m]] - xt_ref)
        v[m] = omega * (-B * env * np.cos(ph) - yt_ref)
    return x, y, u, v


@njit(**_JIT)
def panel_solve(
    bx,
    by,
    bu,
    bv,
    gu,
    gv,
    uw,
    vw,
    xa,
    ya,
    seg,
    x_new,
    y_new,
    wake_circ,
    w_now,
    mu_hist,
    rho,
    free,
    lateral_free,
    mass,
    vel_hist,
    extra,
    drag_force,
    drag_slope,
    slip_in,
):  # pragma: no cover - jitted
    """One flow solve (see panel.VortexFlow.solve for the physics), returning
    (gamma[N+1], gamma_new, velocity[2], mu[N], slip[N], load[N], F_pressure[2]).

    Unknowns: node vortices Gamma_0..N-1, the shed segment's circulation and, when ``free``, the
    reference velocity (U, V). Rows: no penetration at the N collocation points, Kelvin, and
    Newton's law M (w_now U + vel_hist) = F_pressure(Gamma; slip_in lagged) + extra + F_drag,
    with mass = (M_x, M_y).
    (gu, gv): the velocity guess included in the node velocities bu, bv (free case only).
    """
    N = bx.shape[0] - 1
    ell = np.empty(N)
    tx = np.empty(N)
    ty = np.empty(N)
    cx = np.empty(N)
    cy = np.empty(N)
    su = np.empty(N)
    sv = np.empty(N)
    for j in range(N):
        dx = bx[j + 1] - bx[j]
        dy = by[j + 1] - by[j]
        ell[j] = np.sqrt(dx * dx + dy * dy)
        tx[j] = dx / ell[j]
        ty[j] = dy / ell[j]
        cx[j] = 0.5 * (bx[j + 1] + bx[j])
        cy[j] = 0.5 * (by[j + 1] + by[j])
        su[j] = 0.5 * (bu[j + 1] + bu[j]) - gu  # shape velocity (gu = gv = 0 when towed)
        sv[j] = 0.5 * (bv[j + 1] + bv[j]) - gv
    nx = -ty
    ny = tx
    ku, kv = influence(cx, cy, bx[:N], by[:N], 0.0)
    if seg > 1e-9 * ell[N - 1]:
        kun, kvn = segment_velocity(cx, cy, xa, ya, tx[N - 1], ty[N - 1], seg)
    else:
        k1, k2 = influence(cx, cy, np.array([x_new]), np.array([y_new]), 0.0)
        kun = k1[:, 0].copy()
        kvn = k2[:, 0].copy()
    m = N + 3 if free else N + 1
    A = np.zeros((m, m))
    rhs = np.zeros(m)
    for i in range(N):
        for j in range(N):
            A[i, j] = ku[i, j] * nx[i] + kv[i, j] * ny[i]
        A[i, N] = kun[i] * nx[i] + kvn[i] * ny[i]
        rhs[i] = (su[i] - uw[i]) * nx[i] + (sv[i] - vw[i]) * ny[i]
        A[N, i] = 1.0
    A[N, N] = 1.0
    rhs[N] = -wake_circ
    if free:
        for i in range(N):
            A[i, N + 1] = -nx[i]
            A[i, N + 2] = -ny[i]
        # Pressure force linear in Gamma, slip lagged: load_j = rho (ell_j (w_now mu_j + hist_j)
        # - slip_j G_j), mu_j = -sum_(k<=j) Gamma_k, G = node shares (head node: all on panel 0).
        for k in range(2):
            row = N + 1 + k
            nd = nx if k == 0 else ny
            # d/dGamma_i of sum_j ell_j nd_j mu_j = -sum_(j>=i) ell_j nd_j
            acc = 0.0
            for i in range(N - 1, -1, -1):
                acc += ell[i] * nd[i]
                A[row, i] = rho * w_now * acc
            for j in range(N):
                sn = slip_in[j] * nd[j]
                if j == 0:
                    A[row, 0] += rho * sn
                    if N > 1:
                        A[row, 1] += rho * 0.5 * sn
                else:
                    A[row, j] += rho * 0.5 * sn
                    if j + 1 < N:
                        A[row, j + 1] += rho * 0.5 * sn
            A[row, row] = mass[k] * w_now
            r = -mass[k] * vel_hist[k] + extra[k]
            for j in range(N):
                r += rho * ell[j] * nd[j] * mu_hist[j]
            rhs[row] = r
        if not lateral_free:
            for j in range(m):
                A[N + 2, j] = 0.0
            A[N + 2, N + 2] = 1.0
            rhs[N + 2] = 0.0
        A[N + 1, N + 1] -= drag_slope
        rhs[N + 1] += drag_force - drag_slope * gu
    z = np.linalg.solve(A, rhs)
    gamma = np.zeros(N + 1)
    total = wake_circ
    for j in range(N):
        gamma[j] = z[j]
        total += z[j]
    gamma_new = -total  # Kelvin to round-off
    vel = np.zeros(2)
    if free:
        vel[0] = z[N + 1]
        vel[1] = z[N + 2]
    mu = np.empty(N)
    acc = 0.0
    for j in range(N):
        acc -= gamma[j]
        mu[j] = acc
    slip = np.empty(N)
    load = np.empty(N)
    fp = np.zeros(2)
    for i in range(N):
        um = uw[i] + kun[i] * gamma_new
        vm = vw[i] + kvn[i] * gamma_new
        for j in range(N):
            um += ku[i, j] * gamma[j]
            vm += kv[i, j] * gamma[j]
        slip[i] = (um - su[i] - vel[0]) * tx[i] + (vm - sv[i] - vel[1]) * ty[i]
        share = 0.5 * (gamma[i] + gamma[i + 1])
        if i == 0:
            share += 0.5 * gamma[0]
        load[i] = rho * (ell[i] * (w_now * mu[i] + mu_hist[i]) - slip[i] * share)
        fp[0] += load[i] * nx[i]
        fp[1] += load[i] * ny[i]
    return gamma, gamma_new, vel, mu, slip, load, fp


@njit(**_JIT)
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


@njit(**_JIT)
def shed_segment(ell, h):  # pragma: no cover - jitted
    """Where the sheet shed during the last step starts: its distance past the last collocation point.

    The body is a lattice of node vortices (spacing ell, collocation half-way between). The sheet
    shed during a step, of length h = (relative tangential speed at the tail) * dt, is one uniform
    vortex segment [s0, s0 + h]; older wake vortices sit at the middles of their own segments,
    s0 + (m + 1/2) h. A uniform vortex sheet that crosses the trailing edge must induce no normal
    velocity at the last collocation point, or the discrete Kutta condition carries an O(1) error
    that does not vanish as ell -> 0. Summing the upstream lattice, the segment and the downstream
    lattice, with b = s0 / h:

        digamma(b + 3/2) - ln(1 + 1/b) = digamma(1/2) + ln(ell / h),

    whose root tends to s0 = ell exp(digamma(1/2)) = 0.1404 ell as h -> 0 (the sheet then starts
    0.36 ell upstream of the tail node: the node-vortex lattice's effective trailing edge).
    """
    if h <= 1e-9 * ell:
        return ell * _SHEET_START
    target = _DIGAMMA_HALF + math.log(ell / h)
    # Newton in log b: the left side increases monotonically from -inf to +inf.
    lb = math.log(max(_SHEET_START * ell / h, 1e-6))
    for _ in range(100):
        b = math.exp(lb)
        psi, psi1 = _digamma_trigamma(b + 1.5)
        f = psi - math.log1p(1.0 / b) - target
        df = b * (psi1 + 1.0 / (b * (b + 1.0)))
        step = max(min(f / df, 2.0), -2.0)
        lb -= step
        if abs(step) < 1e-13:
            break
    return math.exp(lb) * h


@njit(**_JIT)
def _digamma_trigamma(x):  # pragma: no cover - jitted
    """digamma(x) and trigamma(x) for x > 0: recurrence up to x >= 12, then the asymptotic series."""
    psi = 0.0
    psi1 = 0.0
    while x < 12.0:
        psi -= 1.0 / x
        psi1 += 1.0 / (x * x)
        x += 1.0
    r = 1.0 / (x * x)
    psi += math.log(x) - 0.5 / x - r * (1 / 12 - r * (1 / 120 - r * (1 / 252 - r / 240)))
    psi1 += 1 / x + 0.5 * r + r / x * (1 / 6 - r * (1 / 30 - r * (1 / 42 - r / 30)))
    return psi, psi1


@njit(**_JIT)
def adams_bashforth(x, y, u, v, u1, v1, u2, v2, age, dt, h1, h2, max_order):  # pragma: no cover
    """Advance positions by dt with Adams-Bashforth, in place; shift the velocity history.

    Per vortex, the order is 1 + (number of past velocities it has), capped at max_order; the
    third-order formula needs three equal steps (h1 = h2 = dt), AB2 takes the step ratio dt / h1.
    h1 = 0 means no previous step at all.
    """
    uniform = h1 > 0.0 and h2 > 0.0 and abs(h1 - dt) <= 1e-12 * dt and abs(h2 - dt) <= 1e-12 * dt
    r = dt / h1 if h1 > 0.0 else 0.0
    for i in range(x.shape[0]):
        a = age[i]
        if max_order >= 3 and uniform and a >= 2:
            x[i] += dt * (23.0 / 12.0 * u[i] - 16.0 / 12.0 * u1[i] + 5.0 / 12.0 * u2[i])
            y[i] += dt * (23.0 / 12.0 * v[i] - 16.0 / 12.0 * v1[i] + 5.0 / 12.0 * v2[i])
        elif h1 > 0.0 and a >= 1:
            x[i] += dt * ((1.0 + 0.5 * r) * u[i] - 0.5 * r * u1[i])
            y[i] += dt * ((1.0 + 0.5 * r) * v[i] - 0.5 * r * v1[i])
        else:
            x[i] += dt * u[i]
            y[i] += dt * v[i]
        u2[i] = u1[i]
        v2[i] = v1[i]
        u1[i] = u[i]
        v1[i] = v[i]
        age[i] = a + 1
