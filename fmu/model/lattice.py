"""The body lattice and its linear system: node vortices on the spine, collocation points between them.

Lattice. The spine's N panels (nodes j -> j + 1) carry constant doublets mu_j; a constant doublet
panel is two opposite point vortices at its ends, so the body is a row of node vortices
Gamma_k = mu_(k-1) - mu_k (mu_(-1) = 0 ahead of the head); the tail node carries none after the start
(the Kutta condition: the first wake panel continues the last body panel's doublet, and the shed
circulation appears as one new wake element per step). No penetration holds at the panels'
midpoints (the collocation points). With midpoint collocation the node vortices are the 1/4-3/4
lumped-vortex lattice of a plate shifted by L/(4N): it converges at first order in 1/N.

One solve (:func:`panel_solve`) takes grouped, named inputs (:class:`Spine`, :class:`Shed`,
:class:`Onset`, :class:`Motion`) and returns a :class:`PanelSolution`. Unknowns: the node vortices
Gamma_0 .. Gamma_(N-1), the shed element's circulation and, for a free swimmer, the reference
velocity (U, V). Rows: no penetration at the N collocation points, Kelvin (total circulation zero),
and Newton's law M (w_now U + velocity_history) = F_pressure(Gamma; slip lagged) + extra_force +
F_drag (linearised about the iterate) along x and y.

Pressure jump on panel j (normal force, the paper's): load_j = rho (ell_j D mu_j/Dt - slip_j G_j),
D mu/Dt = w_now mu + mu_history (a backward difference), slip the relative tangential velocity at
the collocation point, G_j the circulation the panel carries (half of each end node's; the head
node's all on panel 0). The shed element and where it starts: :func:`shed_segment`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .jit import kernel
from .vortex import influence, segment_velocity

_DIGAMMA_HALF = -0.5772156649015329 - 2.0 * math.log(2.0)
_SHEET_START = math.exp(-0.5772156649015329) / 4.0  # exp(digamma(1/2))


class Spine(NamedTuple):
    """The spine's N + 1 nodes in the inertial frame: positions (m) and velocities (m/s)."""

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray


class Shed(NamedTuple):
    """The element shed during the step: a uniform vortex segment from (xa, ya) along the tail
    tangent, of length ``length`` (m), or, with length 0, a point vortex at (x, y), which is also the
    segment's centre."""

    xa: float
    ya: float
    length: float
    x: float
    y: float


class Onset(NamedTuple):
    """What the body feels besides its own vortices and the new one, and the time derivative.

    u, v: the wake's velocity at the N collocation points (m/s); wake_circulation: the wake's total
    (m^2/s); w_now, mu_history: D mu/Dt ~ w_now mu + mu_history (1/s, m^2/s^2); density (kg/m^3).
    """

    u: np.ndarray
    v: np.ndarray
    wake_circulation: float
    w_now: float
    mu_history: np.ndarray
    density: float


class Motion(NamedTuple):
    """Newton's law of the reference point as rows of the system (``free``), or none (towed).

    mass: (M_x, M_y), kg/m; velocity_history: the backward difference's past terms of dU/dt (m/s^2
    once multiplied out); extra_force: lagged force (the suction, N/m); drag_force, drag_slope: the
    drag along x and its derivative at the iterate; slip: the lagged slip velocities (N, m/s);
    guess_u, guess_v: the velocity iterate included in the spine's node velocities (m/s);
    lateral_free: False holds V = 0 (a plate whose heave is prescribed).
    """

    free: bool
    lateral_free: bool
    mass: np.ndarray
    velocity_history: np.ndarray
    extra_force: np.ndarray
    drag_force: float
    drag_slope: float
    slip: np.ndarray
    guess_u: float
    guess_v: float


class Frame(NamedTuple):
    """Per panel (N): length ell (m), unit tangent (tx, ty) and normal (nx, ny) = z x t, collocation
    point (cx, cy) and the shape's velocity there (su, sv), m/s."""

    ell: np.ndarray
    tx: np.ndarray
    ty: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    su: np.ndarray
    sv: np.ndarray


class Influence(NamedTuple):
    """Velocity per unit circulation at the collocation points: of the node vortices (ku, kv: N x N)
    and of the shed element (kun, kvn: N)."""

    ku: np.ndarray
    kv: np.ndarray
    kun: np.ndarray
    kvn: np.ndarray


class PanelSolution(NamedTuple):
    """gamma: node vortices (N + 1, m^2/s; the tail's 0); gamma_new: the shed element's; velocity:
    (U, V) when free (else zeros); mu: panel doublets (N); slip: (v_mean - v_sheet) . t at the
    collocation points (N, m/s); load: pressure jump times length per panel, along n (N/m); force:
    the pressure force (Fx, Fy), N/m."""

    gamma: np.ndarray
    gamma_new: float
    velocity: np.ndarray
    mu: np.ndarray
    slip: np.ndarray
    load: np.ndarray
    force: np.ndarray


@kernel
def panel_solve(spine, shed, onset, motion):  # pragma: no cover - jitted
    """One flow solve (module docstring; the physics: panel.VortexFlow.solve): a PanelSolution."""
    N = spine.x.shape[0] - 1
    frame = _panel_frame(spine, motion.guess_u, motion.guess_v)
    infl = _influence(frame, spine, shed)
    m = N + 3 if motion.free else N + 1
    A = np.zeros((m, m))
    rhs = np.zeros(m)
    _flow_rows(A, rhs, frame, infl, onset)
    if motion.free:
        _motion_rows(A, rhs, frame, onset, motion)
    z = np.linalg.solve(A, rhs)
    return _solution(z, frame, infl, onset, motion.free)


@kernel
def _panel_frame(spine, gu, gv):  # pragma: no cover - jitted
    """The Frame of the spine: per panel its length, unit tangent and normal, collocation point (the
    midpoint) and the shape's velocity there (the node velocities' mean less the velocity iterate
    (gu, gv), zero when towed)."""
    bx, by, bu, bv = spine.x, spine.y, spine.u, spine.v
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
        su[j] = 0.5 * (bu[j + 1] + bu[j]) - gu
        sv[j] = 0.5 * (bv[j + 1] + bv[j]) - gv
    return Frame(ell, tx, ty, -ty, tx, cx, cy, su, sv)


@kernel
def _influence(frame, spine, shed):  # pragma: no cover - jitted
    """The Influence of the node vortices and of the shed element (a segment, or a point vortex
    when its length vanishes) at the collocation points (exact kernel)."""
    N = frame.ell.shape[0]
    ku, kv = influence(frame.cx, frame.cy, spine.x[:N], spine.y[:N], 0.0)
    if shed.length > 1e-9 * frame.ell[N - 1]:
        kun, kvn = segment_velocity(
            frame.cx, frame.cy, shed.xa, shed.ya, frame.tx[N - 1], frame.ty[N - 1], shed.length
        )
    else:
        k1, k2 = influence(frame.cx, frame.cy, np.array([shed.x]), np.array([shed.y]), 0.0)
        kun = k1[:, 0].copy()
        kvn = k2[:, 0].copy()
    return Influence(ku, kv, kun, kvn)


@kernel
def _flow_rows(A, rhs, frame, infl, onset):  # pragma: no cover - jitted
    """No penetration at the collocation points (rows 0..N-1) and Kelvin (row N)."""
    N = frame.nx.shape[0]
    nx, ny, su, sv = frame.nx, frame.ny, frame.su, frame.sv
    ku, kv, kun, kvn = infl.ku, infl.kv, infl.kun, infl.kvn
    uw, vw = onset.u, onset.v
    for i in range(N):
        for j in range(N):
            A[i, j] = ku[i, j] * nx[i] + kv[i, j] * ny[i]
        A[i, N] = kun[i] * nx[i] + kvn[i] * ny[i]
        rhs[i] = (su[i] - uw[i]) * nx[i] + (sv[i] - vw[i]) * ny[i]
        A[N, i] = 1.0
    A[N, N] = 1.0
    rhs[N] = -onset.wake_circulation


@kernel
def _motion_rows(A, rhs, frame, onset, motion):  # pragma: no cover - jitted
    """Newton's law along x and y (rows N + 1, N + 2) and the (U, V) columns of no penetration.

    The pressure force is linear in Gamma with the slip lagged: load_j = rho (ell_j (w_now mu_j +
    hist_j) - slip_j G_j), mu_j = -sum_(k<=j) Gamma_k, G = node shares (head node: all on panel 0).
    """
    ell, nx, ny = frame.ell, frame.nx, frame.ny
    N = nx.shape[0]
    m = N + 3
    rho, w_now, slip_in = onset.density, onset.w_now, motion.slip
    for i in range(N):
        A[i, N + 1] = -nx[i]
        A[i, N + 2] = -ny[i]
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
        A[row, row] = motion.mass[k] * w_now
        r = -motion.mass[k] * motion.velocity_history[k] + motion.extra_force[k]
        for j in range(N):
            r += rho * ell[j] * nd[j] * onset.mu_history[j]
        rhs[row] = r
    if not motion.lateral_free:
        for j in range(m):
            A[N + 2, j] = 0.0
        A[N + 2, N + 2] = 1.0
        rhs[N + 2] = 0.0
    A[N + 1, N + 1] -= motion.drag_slope
    rhs[N + 1] += motion.drag_force - motion.drag_slope * motion.guess_u


@kernel
def _solution(z, frame, infl, onset, free):  # pragma: no cover - jitted
    """The PanelSolution of the system's solution z: circulations, doublets, slip and loads."""
    ell, tx, ty, nx, ny, su, sv = frame.ell, frame.tx, frame.ty, frame.nx, frame.ny, frame.su, frame.sv
    ku, kv, kun, kvn = infl.ku, infl.kv, infl.kun, infl.kvn
    N = nx.shape[0]
    rho, w_now, mu_hist, uw, vw = onset.density, onset.w_now, onset.mu_history, onset.u, onset.v
    gamma = np.zeros(N + 1)
    total = onset.wake_circulation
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
    return PanelSolution(gamma, gamma_new, vel, mu, slip, load, fp)


@kernel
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


@kernel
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
