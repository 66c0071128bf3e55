"""Unsteady panel method: constant-strength doublet panels on the spine, a free point-vortex wake.

Conventions (SI, per unit span). Circulations are counter-clockwise positive. Along the spine the
unit tangent t points from head to tail and the panel normal is n = z x t ("upper" side = +n).

Doublets as node vortices. Panel j (nodes j -> j+1) carries the potential jump
mu_j = phi(+n side) - phi(-n side). A constant doublet panel is two opposite point vortices at its
ends, so the spine is a row of node vortices Gamma_k = mu_(k-1) - mu_k, with mu_(-1) = 0 ahead of the
head. Kutta: the first wake panel continues the last body panel's doublet, so the tail node carries
no vortex and the shed circulation appears as one new wake vortex per step. The body unknowns are
Gamma_0 .. Gamma_(N-1); mu_j = -sum_(k<=j) Gamma_k and the bound circulation is -mu_(N-1).

One step (t_n -> t_(n+1)), second order in dt:
1. convect the wake with Adams-Bashforth 2 from the velocities at t_n (desingularised kernel);
2. the circulation shed during the step is a uniform vortex segment along the tail tangent, of
   length (relative tangential fluid speed at the tail) * dt, starting where the lattice
   consistency condition of :func:`shed_segment` puts it; the collocation points feel it as a
   segment (integrated exactly), everything else as a point vortex at its centre, which it
   becomes after the step;
3. solve no-penetration at the N collocation points plus Kelvin (total circulation zero) for the N
   body vortices and the new one;
4. forces: pressure jump delta_p = rho (D mu/Dt + (v_mean - v_sheet).t d(mu)/ds) on each panel, with
   D mu/Dt by second-order backward differences, and the vortex-impulse force
   F = -d/dt rho sum Gamma (y, -x) over body and wake as an independent check. Their difference,
   projected on the head tangent, is the leading-edge suction.
Far wake: vortices more than ``wake_cutoff`` body lengths behind the tail are frozen: they no longer
move nor act on the free wake. They keep their circulation in Kelvin's sum and their (now constant)
impulse, and still act on the body, through multipole summaries of blocks of CLUSTER_SIZE vortices:
dropping their influence outright switches a velocity off within one step, and the backward
difference of the doublets turns each such switch into a force spike.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from .kernels import (
    MULTIPOLE_TERMS,
    add_induced_velocity,
    add_multipole_velocity,
    influence,
    multipole_coefficients,
)

CLUSTER_SIZE = 64
# Time derivatives of the doublets, the impulse and the body motion: backward differences through
# this many past solutions (order 4). The thrust is a small difference of large lateral forces, so
# the derivative's phase error matters: BDF2 moved the towed thrust by 4 % at 20 steps/period.
# Wake convection: Adams-Bashforth of this order.
BACKWARD_ORDER = 4
WAKE_ORDER = 3


@dataclass
class BodyState:
    """Spine nodes in the inertial frame at one instant: positions (m) and velocities (m/s)."""

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray

    @property
    def panels(self) -> int:
        return self.x.shape[0] - 1


@dataclass
class Wake:
    """Point vortices shed from the tail, oldest first. [0, first_active) are frozen."""

    x: np.ndarray
    y: np.ndarray
    gamma: np.ndarray
    u_prev: np.ndarray
    v_prev: np.ndarray
    u_prev2: np.ndarray
    v_prev2: np.ndarray
    age: np.ndarray  # convection steps each vortex has taken as a free vortex
    n: int = 0
    first_active: int = 0
    frozen_circulation: float = 0.0
    frozen_impulse: np.ndarray = field(default_factory=lambda: np.zeros(2))
    # Frozen vortices [0, n_clustered) are summarised by multipole clusters of CLUSTER_SIZE.
    n_clustered: int = 0
    cluster_x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cluster_y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cluster_coef: np.ndarray = field(default_factory=lambda: np.zeros((0, MULTIPOLE_TERMS), complex))
    # The newest vortices, still upstream of the tail node, ride with the tail (see attached_xi).
    attached_xi: list[float] = field(default_factory=list)

    @classmethod
    def empty(cls, capacity: int = 1024) -> Wake:
        z = [np.zeros(capacity) for _ in range(7)]
        return cls(*z, np.zeros(capacity, dtype=np.int64))

    def grow(self) -> None:
        cap = 2 * self.x.shape[0]
        for name in ("x", "y", "gamma", "u_prev", "v_prev", "u_prev2", "v_prev2", "age"):
            old = getattr(self, name)
            new = np.zeros(cap, dtype=old.dtype)
            new[: self.n] = old[: self.n]
            setattr(self, name, new)

    @property
    def active(self) -> slice:
        return slice(self.first_active, self.n)

    @property
    def free(self) -> slice:
        """Active vortices that move with the flow (the attached ones excluded)."""
        return slice(self.first_active, self.n - len(self.attached_xi))

    @property
    def attached(self) -> slice:
        return slice(self.n - len(self.attached_xi), self.n)

    def total_circulation(self) -> float:
        return self.frozen_circulation + float(self.gamma[self.active].sum())

    def impulse(self, x_att: np.ndarray | None = None, y_att: np.ndarray | None = None) -> np.ndarray:
        """sum Gamma (y, -x) over all wake vortices (without rho); the attached ones at (x_att,
        y_att) when given."""
        f = self.free if x_att is not None else self.active
        g = self.gamma[f]
        out = self.frozen_impulse + np.array([g @ self.y[f], -(g @ self.x[f])])
        if x_att is not None:
            ga = self.gamma[self.attached]
            out = out + np.array([ga @ y_att, -(ga @ x_att)])
        return out

    def copy(self) -> Wake:
        return copy.deepcopy(self)

    def cluster_frozen(self, tail_x: float, tail_y: float) -> None:
        """Summarise each full block of CLUSTER_SIZE frozen vortices by a multipole expansion.

        A block is summarised only while its radius is below a quarter of its distance to the
        tail: the truncated series (MULTIPOLE_TERMS terms) then errs by < 4^-12 relative.
        """
        while self.first_active - self.n_clustered >= CLUSTER_SIZE:
            b = slice(self.n_clustered, self.n_clustered + CLUSTER_SIZE)
            xc, yc = float(self.x[b].mean()), float(self.y[b].mean())
            radius = float(np.hypot(self.x[b] - xc, self.y[b] - yc).max())
            if radius > 0.25 * math.hypot(tail_x - xc, tail_y - yc):
                break
            a = multipole_coefficients(self.x[b], self.y[b], self.gamma[b], xc, yc)
            self.cluster_x = np.append(self.cluster_x, xc)
            self.cluster_y = np.append(self.cluster_y, yc)
            self.cluster_coef = np.vstack((self.cluster_coef, a[None, :]))
            self.n_clustered += CLUSTER_SIZE

    def add_frozen_velocity(self, px: np.ndarray, py: np.ndarray, u: np.ndarray, v: np.ndarray) -> None:
        """Velocity of the frozen far wake at points p (exact kernel; they are far away)."""
        b = slice(self.n_clustered, self.first_active)
        add_induced_velocity(px, py, self.x[b], self.y[b], self.gamma[b], 0.0, u, v)
        if self.cluster_x.shape[0]:
            add_multipole_velocity(px, py, self.cluster_x, self.cluster_y, self.cluster_coef, u, v)


@dataclass
class FlowSolution:
    """The flow at one instant, as solved for a given body state (not yet committed)."""

    t: float
    gamma: np.ndarray  # body node vortices, N + 1 (the tail node's is zero after the start)
    gamma_new: float  # the vortex shed during this step (0 at the start)
    x_new: float
    y_new: float
    mu: np.ndarray  # panel doublets, N
    force_pressure: np.ndarray  # (Fx, Fy), N/m: normal panel forces only (the paper's force)
    force_impulse: np.ndarray  # (Fx, Fy), N/m: total force from the vortex impulse
    suction: np.ndarray  # leading-edge suction, along the head tangent, N/m
    impulse: np.ndarray  # rho sum Gamma (y, -x), kg/s per span
    panel_load: np.ndarray  # delta_p * panel length, N/m, per panel (along n)
    slip: np.ndarray | None = None  # (v_mean - v_sheet) . t at the collocation points, m/s
    velocity: np.ndarray | None = None  # (U, V) of the reference point, when solved for
    # The attached near wake after this step (oldest first, the new vortex last): distances past
    # the last collocation point, positions, and the distance of the tail node.
    attached_xi: np.ndarray | None = None
    attached_x: np.ndarray | None = None
    attached_y: np.ndarray | None = None
    tail_xi: float = 0.0

    @property
    def bound_circulation(self) -> float:
        return float(self.gamma.sum())


@dataclass
class Newton:
    """Newton's law for the reference point, as extra rows of the flow's linear system.

    M dU/dt = F_pressure + extra_force + F_drag, with dU/dt by the same backward differences as the
    doublets (w_now U + velocity_history, velocity_history = sum of the past terms), the drag
    linearised about the guess (drag_force + drag_slope (U - U_guess), x only), the slip velocity of
    the pressure term taken from the previous iterate, and extra_force (the leading-edge suction,
    when selected) lagged the same way. Iterating to a fixed point makes all of it implicit.
    """

    mass: float
    velocity_history: np.ndarray
    velocity_guess: np.ndarray
    drag_force: float
    drag_slope: float
    extra_force: np.ndarray
    slip: np.ndarray | None = None
    lateral_free: bool = True  # False: V = 0 (a plate whose heave is prescribed)


def shed_segment(ell: float, h: float) -> float:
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


def segment_influence(px, py, xa, ya, ex, ey, h):
    """Velocity per unit circulation at points p of a uniform vortex segment from a along e, length h.

    u - i v = -i / (2 pi h e) ln((z - a) / (z - a - h e)); it tends to a point vortex far away.
    """
    e = complex(ex, ey)
    z = px + 1j * py
    za = complex(xa, ya)
    w = (-1j / (2.0 * math.pi * h * e)) * np.log((z - za) / (z - za - h * e))
    return w.real, -w.imag


def _digamma_trigamma(x: float) -> tuple[float, float]:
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


_DIGAMMA_HALF = -0.5772156649015329 - 2.0 * math.log(2.0)
_SHEET_START = math.exp(-0.5772156649015329) / 4.0


def backward_weights(times: tuple[float, ...]) -> np.ndarray:
    """Weights w_i with f'(t_last) ~ sum_i w_i f(t_i): the derivative of the Lagrange polynomial
    through all the points (backward differentiation of order len(times) - 1, any step sizes)."""
    t = np.asarray(times, dtype=float)
    t = (t - t[-1]) / (t[-1] - t[-2])  # scale to O(1) for a well-conditioned solve
    m = t.shape[0]
    V = np.vander(t, m, increasing=True).T  # rows: powers 0..m-1
    rhs = np.zeros(m)
    rhs[1] = 1.0  # d/dt of t^p at t = 0 is 1 for p = 1 only
    return np.linalg.solve(V, rhs) / (times[-1] - times[-2])


class VortexFlow:
    """The fluid side of the swimmer: body vortices, wake, and their history for time derivatives.

    Parameters: ``length`` L (m), ``density`` rho (kg/m^3), ``vortex_core`` delta (m, Krasny radius
    for every velocity induced on or by wake vortices), ``wake_cutoff`` (m behind the tail).
    Drive it with :meth:`start` once, then per step :meth:`convect_wake`, :meth:`solve` (as often as
    a coupling iteration needs; it changes nothing) and :meth:`commit`.
    """

    def __init__(self, length: float, density: float, vortex_core: float, wake_cutoff: float):
        self.length = length
        self.rho = density
        self.delta2 = vortex_core**2
        self.wake_cutoff = wake_cutoff
        self.wake = Wake.empty()
        self.history: list[FlowSolution] = []  # the last two committed solutions
        self._u_tail = np.zeros(2)  # fluid velocity at the tail at the last committed time
        self._pending: tuple[np.ndarray, np.ndarray] | None = None
        self.t = 0.0

    # -- geometry -----------------------------------------------------------------------------
    @staticmethod
    def _panels(body: BodyState):
        dx = np.diff(body.x)
        dy = np.diff(body.y)
        ell = np.hypot(dx, dy)
        tx, ty = dx / ell, dy / ell
        cx = 0.5 * (body.x[1:] + body.x[:-1])
        cy = 0.5 * (body.y[1:] + body.y[:-1])
        cu = 0.5 * (body.u[1:] + body.u[:-1])
        cv = 0.5 * (body.v[1:] + body.v[:-1])
        return ell, tx, ty, -ty, tx, cx, cy, cu, cv

    def _wake_velocity_at(
        self, px: np.ndarray, py: np.ndarray, delta2: float = 0.0, attached: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Velocity the wake induces at body points: active vortices (the attached ones at their
        stored positions, unless ``attached`` is false), then the frozen ones."""
        u = np.zeros(px.shape[0])
        v = np.zeros(px.shape[0])
        w = self.wake
        a = w.active if attached else w.free
        add_induced_velocity(px, py, w.x[a], w.y[a], w.gamma[a], delta2, u, v)
        w.add_frozen_velocity(px, py, u, v)
        return u, v

    # -- the three verbs of a step -------------------------------------------------------------
    def start(self, body: BodyState, t: float = 0.0) -> FlowSolution:
        """Impulsive start: the non-circulatory flow (no wake, total circulation zero, no Kutta)."""
        self.t = t
        N = body.panels
        ell, tx, ty, nx, ny, cx, cy, cu, cv = self._panels(body)
        ku, kv = influence(cx, cy, body.x, body.y, 0.0)
        A = np.empty((N + 1, N + 1))
        A[:N] = ku * nx[:, None] + kv * ny[:, None]
        A[N] = 1.0
        rhs = np.concatenate((cu * nx + cv * ny, [0.0]))
        gamma = np.linalg.solve(A, rhs)
        gamma[N] = -gamma[:N].sum()  # Kelvin to round-off
        mu = -np.cumsum(gamma[:N])
        imp = self.rho * np.array([gamma @ body.y, -(gamma @ body.x)])
        zero = np.zeros(2)
        sol = FlowSolution(t, gamma, 0.0, np.nan, np.nan, mu, zero, zero, zero, imp, np.zeros(N), np.zeros(N))
        self.history = [sol]
        self._body = body
        self._u_tail = self._fluid_velocity_at_tail(body, gamma)
        return sol

    def convect_wake(self, dt: float) -> None:
        """Move the free wake from t_n to t_n + dt with Adams-Bashforth of order up to WAKE_ORDER.

        A vortex that has taken k free steps has k past velocities: Euler, then AB2, then AB3 (AB2
        again for a step whose length differs from the previous ones').
        """
        w = self.wake
        f = w.free
        if f.stop <= f.start:
            return
        u, v = self._velocities_at_free_wake()
        age = w.age[f]
        h1, h2 = self._last_dt, self._last_dt2
        cu = np.ones(age.shape[0])
        c1 = np.zeros_like(cu)
        c2 = np.zeros_like(cu)
        if h1:
            r = dt / h1
            two = age >= 1
            cu[two], c1[two] = 1.0 + 0.5 * r, -0.5 * r
            uniform = h2 is not None and abs(h1 - dt) <= 1e-12 * dt and abs(h2 - dt) <= 1e-12 * dt
            if WAKE_ORDER >= 3 and uniform:
                three = age >= 2
                cu[three], c1[three], c2[three] = 23 / 12, -16 / 12, 5 / 12
        w.x[f] += dt * (cu * u + c1 * w.u_prev[f] + c2 * w.u_prev2[f])
        w.y[f] += dt * (cu * v + c1 * w.v_prev[f] + c2 * w.v_prev2[f])
        w.u_prev2[f] = w.u_prev[f]
        w.v_prev2[f] = w.v_prev[f]
        w.u_prev[f] = u
        w.v_prev[f] = v
        w.age[f] += 1

    def _velocities_at_free_wake(self) -> tuple[np.ndarray, np.ndarray]:
        w, a, f = self.wake, self.wake.active, self.wake.free
        body, gamma = self._body, self.history[-1].gamma
        px, py = w.x[f], w.y[f]
        u = np.zeros(px.shape[0])
        v = np.zeros(px.shape[0])
        add_induced_velocity(px, py, body.x, body.y, gamma, self.delta2, u, v)
        # Plain all-pairs sum (the self term vanishes with delta > 0): it vectorises, and beat
        # the pairwise-symmetric loop by 6x in pair throughput.
        add_induced_velocity(px, py, w.x[a], w.y[a], w.gamma[a], self.delta2, u, v)
        return u, v

    def _fluid_velocity_at_tail(self, body: BodyState, gamma: np.ndarray) -> np.ndarray:
        px, py = body.x[-1:], body.y[-1:]
        u, v = self._wake_velocity_at(px, py, self.delta2)
        add_induced_velocity(px, py, body.x, body.y, gamma, self.delta2, u, v)
        return np.array([u[0], v[0]])

    def solve(self, body: BodyState, t: float, newton: Newton | None = None) -> FlowSolution:
        """Flow at time t for the body state given, with one new shed vortex. Changes no state.

        With ``newton`` the velocity (U, V) of the reference point is an unknown too, closed by
        Newton's law (see :class:`Newton`); ``body.u, body.v`` then hold the shape velocities plus
        ``newton.velocity_guess``, which only serves the placement of the shed vortex.
        """
        N = body.panels
        ell, tx, ty, nx, ny, cx, cy, cu, cv = self._panels(body)
        past = self.history[-BACKWARD_ORDER:]
        weights = backward_weights(tuple(p.t for p in past) + (t,))
        w_now = weights[-1]

        # The sheet shed during the step: a uniform segment [s0, s0 + seg] (see shed_segment).
        h = t - past[-1].t
        q = (self._u_tail[0] - body.u[-1]) * tx[-1] + (self._u_tail[1] - body.v[-1]) * ty[-1]
        q = max(q, 0.0)  # never place it upstream onto the body
        seg = h * q
        s0 = shed_segment(ell[-1], seg)
        # Vortices still upstream of the tail node ride with the tail, one segment further per step.
        xi_att = np.asarray(self.wake.attached_xi) + seg
        x_att = cx[-1] + xi_att * tx[-1]
        y_att = cy[-1] + xi_att * ty[-1]
        g_att = self.wake.gamma[self.wake.attached]
        x_new = cx[-1] + (s0 + 0.5 * seg) * tx[-1]  # the segment's centre: its impulse and far field
        y_new = cy[-1] + (s0 + 0.5 * seg) * ty[-1]

        ku, kv = influence(cx, cy, body.x[:N], body.y[:N], 0.0)
        if seg > 1e-9 * ell[-1]:
            xa, ya = cx[-1] + s0 * tx[-1], cy[-1] + s0 * ty[-1]
            ku_new, kv_new = segment_influence(cx, cy, xa, ya, tx[-1], ty[-1], seg)
        else:
            ku_new, kv_new = influence(cx, cy, np.array([x_new]), np.array([y_new]), 0.0)
            ku_new, kv_new = ku_new, kv_new
        uw, vw = self._wake_velocity_at(cx, cy, attached=False)
        add_induced_velocity(cx, cy, x_att, y_att, g_att, 0.0, uw, vw)
        wake_circ = self.wake.total_circulation()
        free = newton is not None
        m = N + 1 + (2 if free else 0)
        A = np.zeros((m, m))
        rhs = np.zeros(m)
        A[:N, :N] = ku * nx[:, None] + kv * ny[:, None]
        A[:N, N] = ku_new * nx + kv_new * ny
        A[N, : N + 1] = 1.0
        rhs[N] = -wake_circ
        if not free:
            rhs[:N] = (cu - uw) * nx + (cv - vw) * ny
        else:
            g = newton.velocity_guess
            su, sv = cu - g[0], cv - g[1]  # shape velocities at the collocation points
            rhs[:N] = (su - uw) * nx + (sv - vw) * ny
            A[:N, N + 1] = -nx
            A[:N, N + 2] = -ny
            # Pressure force, linear in Gamma with the slip velocity lagged:
            # load_j = rho (ell_j (w_now mu_j + hist_j) - slip_j G_j),
            # mu = C Gamma (C_jk = -1 for k <= j), G = S Gamma (the node shares).
            C = -np.tri(N)
            S = 0.5 * (np.eye(N) + np.eye(N, k=1))
            S[0, 0] = 1.0
            hist = sum(w * p.mu for w, p in zip(weights[:-1], past, strict=True))
            slip = newton.slip if newton.slip is not None else past[-1].slip
            for k, n_dir in enumerate((nx, ny)):
                row = N + 1 + k
                A[row, :N] = -self.rho * (w_now * (ell * n_dir) @ C - (slip * n_dir) @ S)
                A[row, row] = newton.mass * w_now
                rhs[row] = (
                    -newton.mass * newton.velocity_history[k]
                    + self.rho * (ell * n_dir) @ hist
                    + newton.extra_force[k]
                )
            if not newton.lateral_free:
                A[N + 2] = 0.0
                A[N + 2, N + 2] = 1.0
                rhs[N + 2] = 0.0
            A[N + 1, N + 1] -= newton.drag_slope
            rhs[N + 1] += newton.drag_force - newton.drag_slope * g[0]
        z = np.linalg.solve(A, rhs)
        gamma = np.zeros(N + 1)
        gamma[:N] = z[:N]
        gamma_new = -(gamma.sum() + wake_circ)  # Kelvin to round-off
        velocity = None
        if free:
            velocity = z[N + 1 : N + 3].copy()
            cu = su + velocity[0]
            cv = sv + velocity[1]

        # Pressure force on each panel.
        mu = -np.cumsum(gamma[:N])
        dmu = w_now * mu + sum(w * p.mu for w, p in zip(weights[:-1], past, strict=True))
        um = ku @ gamma[:N] + ku_new * gamma_new + uw
        vm = kv @ gamma[:N] + kv_new * gamma_new + vw
        share = 0.5 * (gamma[:-1] + gamma[1:])  # each node's vortex split over its two panels
        share[0] += 0.5 * gamma[0]  # the head node has one panel only
        slip = (um - cu) * tx + (vm - cv) * ty
        load = self.rho * (ell * dmu - slip * share)
        f_p = np.array([load @ nx, load @ ny])

        imp = self.rho * (
            np.array([gamma @ body.y + gamma_new * y_new, -(gamma @ body.x + gamma_new * x_new)])
            + self.wake.impulse(x_att, y_att)
        )
        f_i = -(w_now * imp + sum(w * p.impulse for w, p in zip(weights[:-1], past, strict=True)))
        d = f_i - f_p
        along = d[0] * tx[0] + d[1] * ty[0]
        suction = np.array([along * tx[0], along * ty[0]])
        return FlowSolution(
            t,
            gamma,
            gamma_new,
            x_new,
            y_new,
            mu,
            f_p,
            f_i,
            suction,
            imp,
            load,
            slip,
            velocity,
            np.append(xi_att, s0 + 0.5 * seg),
            np.append(x_att, x_new),
            np.append(y_att, y_new),
            0.5 * ell[-1],
        )

    def commit(self, body: BodyState, sol: FlowSolution) -> None:
        """Accept a solution: add its shed vortex to the wake, freeze the far wake, keep history."""
        w = self.wake
        if w.n == w.x.shape[0]:
            w.grow()
        w.gamma[w.n] = sol.gamma_new
        w.age[w.n] = 0
        w.n += 1
        att = slice(w.n - sol.attached_xi.shape[0], w.n)
        w.x[att], w.y[att] = sol.attached_x, sol.attached_y
        # Those now past the tail node are released into the free wake (history starts afresh).
        keep = sol.attached_xi < sol.tail_xi
        w.attached_xi = sol.attached_xi[keep].tolist()
        self._last_dt2 = self._last_dt
        self._last_dt = sol.t - self.history[-1].t
        self.history = self.history[-BACKWARD_ORDER + 1 :] + [sol] if BACKWARD_ORDER > 1 else [sol]
        self._body = body
        self.t = sol.t
        self._freeze_far_wake(body)
        self._u_tail = self._fluid_velocity_at_tail(body, sol.gamma)

    _last_dt: float | None = None
    _last_dt2: float | None = None

    def _freeze_far_wake(self, body: BodyState) -> None:
        w = self.wake
        limit = body.x[-1] - self.wake_cutoff
        i = w.first_active
        while i < w.n - len(w.attached_xi) and w.x[i] < limit:
            w.frozen_circulation += w.gamma[i]
            w.frozen_impulse += (w.gamma[i] * w.y[i], -w.gamma[i] * w.x[i])
            i += 1
        w.first_active = i
        w.cluster_frozen(body.x[-1], body.y[-1])

    def total_circulation(self) -> float:
        """Bound plus all wake circulation at the last committed time (zero by Kelvin)."""
        return self.history[-1].bound_circulation + self.wake.total_circulation()
