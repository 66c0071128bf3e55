"""The quarter lattice's per-iteration arithmetic in numba (the formulas: quarter_solve.py's docstring).

A step's coupling iterations share everything but the velocity iterate and the lagged terms
(:class:`StepArrays`, made once per step by quarter_solve.prepare); one iteration is
:func:`iterate`: the force rows with the lagged terms, the linear system, and the solution's forces.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .jit import kernel


class StepArrays(NamedTuple):
    """The lattice (vortices: positions, normals, shape velocities; collocation points: normals and
    shape velocities; the edge's position and normal; the head's tangent), the wake's velocity at
    the lattice as const + coef * G_now (2N rows, collocation first), the bound vortices' influence
    at the collocation points (ku, kv) and at each other (kuv, kvv, no self term), the backward
    difference's weight w_now and its history sums, rho and the element length h."""

    xv: np.ndarray
    yv: np.ndarray
    nvx: np.ndarray
    nvy: np.ndarray
    cnx: np.ndarray
    cny: np.ndarray
    su: np.ndarray
    sv: np.ndarray
    vu: np.ndarray
    vv: np.ndarray
    tail: np.ndarray
    tail_normal: np.ndarray
    head_tangent: np.ndarray
    u_const: np.ndarray
    v_const: np.ndarray
    u_coef: np.ndarray
    v_coef: np.ndarray
    ku: np.ndarray
    kv: np.ndarray
    kuv: np.ndarray
    kvv: np.ndarray
    hist_body_impulse: np.ndarray
    hist_bound_total: float
    hist_tail_term: np.ndarray
    hist_gamma: np.ndarray
    hist_mu: np.ndarray
    w_now: float
    rho: float
    h: float


class Coupling(NamedTuple):
    """One iteration's inputs: Newton's rows when ``free`` (masses, the backward difference's past
    terms of dU/dt, the lagged extra force, the drag and its slope at the iterate guess_u), and the
    lagged terms (suction, G, tangential velocities at the vortices)."""

    free: bool
    lateral_free: bool
    mass: np.ndarray
    velocity_history: np.ndarray
    extra_force: np.ndarray
    drag_force: float
    drag_slope: float
    guess_u: float
    lag_suction: np.ndarray
    lag_G: float
    lag_tangential: np.ndarray


class Iterate(NamedTuple):
    """One iteration's solution: circulations (N), (U, V) (zeros when towed), the suction, pressure
    and total forces (N/m), the tangential relative velocities at the vortices (m/s), the element
    mean potential jumps and loads, and G."""

    gamma: np.ndarray
    velocity: np.ndarray
    suction: np.ndarray
    force_pressure: np.ndarray
    force_impulse: np.ndarray
    tangential: np.ndarray
    mu_mean: np.ndarray
    load: np.ndarray
    G: float


@kernel
def history_at(pts, vals, lam, k):  # pragma: no cover - jitted
    """Lagrange interpolation of (pts, vals) (ascending pts; the last point is the current one, its
    value unknown) at each lam through the k nearest points: (const, coef) with the value
    const + coef * (the current value); 0 for lam <= 0 (before the start)."""
    n = pts.shape[0]
    k = min(k, n)
    m = lam.shape[0]
    const = np.zeros(m)
    coef = np.zeros(m)
    for q in range(m):
        x = lam[q]
        if x <= 0.0:
            continue
        i = np.searchsorted(pts, x)
        lo = min(max(i - k // 2, 0), n - k)
        for a in range(lo, lo + k):
            w = 1.0
            for b in range(lo, lo + k):
                if b != a:
                    w *= (x - pts[b]) / (pts[a] - pts[b])
            if a == n - 1:
                coef[q] += w
            else:
                const[q] += w * vals[a]
    return const, coef


@kernel
def force_rows(s, lag_suction, lag_G, lag_tangential):  # pragma: no cover - jitted
    """(fa, fb, pa, pb): the total and the pressure force as rows, F = a @ Gamma + b."""
    N = s.xv.shape[0]
    rho, w_now, h = s.rho, s.w_now, s.h
    tail0, tail1 = s.tail[1], -s.tail[0]
    turn0, turn1 = -s.tail_normal[0], -s.tail_normal[1]
    fa = np.empty((2, N))
    pa = np.empty((2, N))
    for k in range(N):
        uw = s.u_const[N + k] + s.u_coef[N + k] * lag_G
        vw = s.v_const[N + k] + s.v_coef[N + k] * lag_G
        fa[0, k] = -w_now * rho * s.yv[k] + rho * vw + rho * w_now * (tail0 - 0.25 * h * turn0)
        fa[1, k] = w_now * rho * s.xv[k] - rho * uw + rho * w_now * (tail1 - 0.25 * h * turn1)
        ax = -(s.tail[1] - s.yv[k])
        ay = s.tail[0] - s.xv[k]
        pa[0, k] = -rho * w_now * ax - rho * lag_tangential[k] * s.nvx[k]
        pa[1, k] = -rho * w_now * ay - rho * lag_tangential[k] * s.nvy[k]
    fb = np.empty(2)
    fb[0] = -s.hist_body_impulse[0] + rho * s.hist_bound_total * tail0 - rho * 0.25 * h * s.hist_tail_term[0]
    fb[1] = -s.hist_body_impulse[1] + rho * s.hist_bound_total * tail1 - rho * 0.25 * h * s.hist_tail_term[1]
    pb = np.zeros(2)
    for k in range(N):
        pb[0] -= rho * (-(s.tail[1] - s.yv[k])) * s.hist_gamma[k]
        pb[1] -= rho * (s.tail[0] - s.xv[k]) * s.hist_gamma[k]
    # The junction load along the edge's normal n: the pressure force's lateral part is the total's
    # less the suction's.
    n0, n1 = s.tail_normal[0], s.tail_normal[1]
    for k in range(N):
        d = (fa[1, k] - pa[1, k]) / n1
        pa[0, k] += n0 * d
        pa[1, k] += n1 * d
    d = (fb[1] - lag_suction[1] - pb[1]) / n1
    pb[0] += n0 * d
    pb[1] += n1 * d
    return fa, fb, pa, pb


@kernel
def solve_system(s, c, pa, pb):  # pragma: no cover - jitted
    """No penetration at the collocation points and, when free, Newton's law: (Gamma, U, V)."""
    N = s.xv.shape[0]
    m = N + 2 if c.free else N
    A = np.zeros((m, m))
    rhs = np.zeros(m)
    for i in range(N):
        share = s.u_coef[i] * s.cnx[i] + s.v_coef[i] * s.cny[i]  # the wake's G_now share
        for j in range(N):
            A[i, j] = s.ku[i, j] * s.cnx[i] + s.kv[i, j] * s.cny[i] + share
        rhs[i] = (s.su[i] - s.u_const[i]) * s.cnx[i] + (s.sv[i] - s.v_const[i]) * s.cny[i]
    if c.free:
        for i in range(N):
            A[i, N] = -s.cnx[i]
            A[i, N + 1] = -s.cny[i]
        for k in range(2):
            for j in range(N):
                A[N + k, j] = -pa[k, j]
            A[N + k, N + k] = c.mass[k] * s.w_now
            rhs[N + k] = -c.mass[k] * c.velocity_history[k] + c.extra_force[k] + pb[k]
        A[N, N] -= c.drag_slope
        rhs[N] += c.drag_force - c.drag_slope * c.guess_u
        if not c.lateral_free:
            for j in range(m):
                A[N + 1, j] = 0.0
            A[N + 1, N + 1] = 1.0
            rhs[N + 1] = 0.0
    return np.linalg.solve(A, rhs)


@kernel
def _suction_and_tangential(s, gamma, velocity, G):  # pragma: no cover - jitted
    """The suction vector and the relative tangential velocity at each vortex."""
    N = gamma.shape[0]
    rest_c = np.empty(N)  # minus the bound vortices' normal velocity at the collocation points
    for i in range(N):
        u = 0.0
        v = 0.0
        for j in range(N):
            u += s.ku[i, j] * gamma[j]
            v += s.kv[i, j] * gamma[j]
        rest_c[i] = -(u * s.cnx[i] + v * s.cny[i])
    total = 0.0
    tangential = np.empty(N)
    for k in range(N):
        ub = 0.0
        vb = 0.0
        for j in range(N):
            ub += s.kuv[k, j] * gamma[j]
            vb += s.kvv[k, j] * gamma[j]
        if k > 0:
            rest = 0.5 * (rest_c[k - 1] + rest_c[k])
        elif N > 1:
            rest = 1.5 * rest_c[0] - 0.5 * rest_c[1]
        else:
            rest = rest_c[0]
        total += gamma[k] * (ub * s.nvx[k] + vb * s.nvy[k] + rest)
        vel_u = ub + s.u_const[N + k] + s.u_coef[N + k] * G - s.vu[k] - velocity[0]
        vel_v = vb + s.v_const[N + k] + s.v_coef[N + k] * G - s.vv[k] - velocity[1]
        tangential[k] = vel_u * s.nvy[k] - vel_v * s.nvx[k]
    suction = np.empty(2)
    suction[0] = s.rho * total * s.head_tangent[0]
    suction[1] = s.rho * total * s.head_tangent[1]
    return suction, tangential


@kernel
def iterate(s, c):  # pragma: no cover - jitted
    """One coupling iteration (module docstring): an Iterate."""
    N = s.xv.shape[0]
    fa, fb, pa, pb = force_rows(s, c.lag_suction, c.lag_G, c.lag_tangential)
    z = solve_system(s, c, pa, pb)
    gamma = z[:N].copy()
    velocity = np.zeros(2)
    if c.free:
        velocity[0] = z[N]
        velocity[1] = z[N + 1]
    G = 0.0
    for k in range(N):
        G += gamma[k]
    suction, tangential = _suction_and_tangential(s, gamma, velocity, G)
    fa, fb, pa, pb = force_rows(s, suction, G, tangential)
    fp = pb.copy()
    fi = fb.copy()
    for k in range(N):
        for i in range(2):
            fp[i] += pa[i, k] * gamma[k]
            fi[i] += fa[i, k] * gamma[k]
    mu_mean = np.empty(N)
    load = np.empty(N)
    acc = 0.0
    for k in range(N):
        before = acc
        acc -= gamma[k]
        mu_mean[k] = 0.25 * before + 0.75 * acc
        load[k] = s.rho * (s.h * (s.w_now * mu_mean[k] + s.hist_mu[k]) - gamma[k] * tangential[k])
    return Iterate(gamma, velocity, suction, fp, fi, tangential, mu_mean, load, G)


@kernel
def load_parts(body, gamma, tangential, load, force_pressure, rho, h):  # pragma: no cover - jitted
    """The lattice's pressure loads, each where it acts (quarter.QuarterFlow.deformation_power and
    pressure_moment): (mu_rate, kj, junction). mu_rate_k = d mu_k/dt, the potential jump's rate,
    constant between vortex k and k + 1 (the last up to the edge); kj_k = rho V_k Gamma_k, minus the
    Kutta-Joukowski load along n at vortex k; junction, the load along the edge's normal (the
    pressure force less the others). body: the stations (head, then per element its vortex and
    collocation point, then the edge) as (x, y, u, v, t_x, t_y), n = (-t_y, t_x); load_k =
    rho (h d(mu_mean_k)/dt - V_k Gamma_k), mu_mean_k = mu_(k-1)/4 + 3 mu_k/4 (mu_(-1) = 0)."""
    x, y, u, v, tx, ty = body
    N = gamma.shape[0]
    mu_rate = np.empty(N)
    kj = np.empty(N)
    fx = 0.0
    fy = 0.0
    rate = 0.0
    for k in range(N):
        iv, nxt = 1 + 2 * k, 3 + 2 * k  # vortex k, vortex k + 1 (or the edge)
        kj[k] = rho * tangential[k] * gamma[k]
        rate = (4.0 * (load[k] + kj[k]) / (rho * h) - rate) / 3.0
        mu_rate[k] = rate
        fx += -rho * rate * (y[nxt] - y[iv]) + kj[k] * ty[iv]
        fy += rho * rate * (x[nxt] - x[iv]) - kj[k] * tx[iv]
    te = 2 * N + 1
    junction = (force_pressure[0] - fx) * -ty[te] + (force_pressure[1] - fy) * tx[te]
    return mu_rate, kj, junction


@kernel
def deformation_power(
    body, ref, gamma, tangential, load, force_pressure, rho, h
):  # pragma: no cover - jitted
    """P = -int delta_p w ds (W/m), w = n . (v - ref) (quarter.QuarterFlow.deformation_power): the
    body's stations and the solution's loads as :func:`load_parts` takes them, the reference
    velocity ref = (U, V).

    Element k's mu_k weighs int w over [s_k, s_(k+1)] (Simpson; the last, 3h/4 long:
    h (3 w_v + 9 w_c) / 16); the point load -rho V_k Gamma_k weighs w at vortex k; the junction load
    weighs w at the edge."""
    x, y, u, v, tx, ty = body
    mu_rate, kj, junction = load_parts(body, gamma, tangential, load, force_pressure, rho, h)
    N = gamma.shape[0]
    power = 0.0
    for k in range(N):
        iv, ic, nxt = 1 + 2 * k, 2 + 2 * k, 3 + 2 * k  # vortex k, its collocation point, the next
        wv = -ty[iv] * (u[iv] - ref[0]) + tx[iv] * (v[iv] - ref[1])
        wc = -ty[ic] * (u[ic] - ref[0]) + tx[ic] * (v[ic] - ref[1])
        if k < N - 1:
            wn = -ty[nxt] * (u[nxt] - ref[0]) + tx[nxt] * (v[nxt] - ref[1])
            span = h / 6.0 * (wv + 4.0 * wc + wn)
        else:
            span = h * (3.0 * wv + 9.0 * wc) / 16.0
        power += -rho * mu_rate[k] * span + kj[k] * wv
    te = 2 * N + 1
    nx, ny = -ty[te], tx[te]
    return power - junction * (nx * (u[te] - ref[0]) + ny * (v[te] - ref[1]))


@kernel
def pressure_moment(
    body, point, gamma, tangential, load, force_pressure, rho, h
):  # pragma: no cover - jitted
    """M = int (r - point) x delta_p n ds (N m/m, counter-clockwise: nose-up for a head at +x), the
    moment of the lattice's pressure loads (:func:`load_parts`, same arguments) about ``point``.

    A uniform load p n ds on a stretch of the spine from r_a to r_b has the moment
    p int (r - point) x R(dr) = p int (r - point) . dr = p (|r_b - point|^2 - |r_a - point|^2) / 2
    (R a quarter turn, n ds = R(dr)): exact whatever the spine's shape between the points, as the
    force's rho mu_rate R(r_b - r_a) is. The point loads act at the vortices and the edge."""
    x, y, u, v, tx, ty = body
    mu_rate, kj, junction = load_parts(body, gamma, tangential, load, force_pressure, rho, h)
    N = gamma.shape[0]
    moment = 0.0
    for k in range(N):
        iv, nxt = 1 + 2 * k, 3 + 2 * k
        ax, ay = x[iv] - point[0], y[iv] - point[1]
        bx, by = x[nxt] - point[0], y[nxt] - point[1]
        moment += 0.5 * rho * mu_rate[k] * (bx * bx + by * by - ax * ax - ay * ay)
        moment -= kj[k] * (ax * tx[iv] + ay * ty[iv])  # (r - point) x (-kj n) = -kj (r - point) . t
    te = 2 * N + 1
    ex, ey = x[te] - point[0], y[te] - point[1]
    return moment + junction * (ex * tx[te] + ey * ty[te])
