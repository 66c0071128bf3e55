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
2. place the new vortex at the material point shed at t_(n+1/2): half a step downstream of the tail,
   along the tail tangent, with the relative tangential fluid speed there (mid-point lumping of the
   vorticity shed during the step, which makes the near wake second order);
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
    wake_self_velocity,
)

CLUSTER_SIZE = 64
# Time derivatives of the doublets and of the impulse: backward differences through this many past
# solutions (3: third order, error ~ (omega dt)^3 / 4; 2 would be BDF2, error ~ (omega dt)^2 / 3).
BACKWARD_ORDER = int(__import__("os").environ.get("BO", "3"))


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
    n: int = 0
    first_active: int = 0
    frozen_circulation: float = 0.0
    frozen_impulse: np.ndarray = field(default_factory=lambda: np.zeros(2))
    # Frozen vortices [0, n_clustered) are summarised by multipole clusters of CLUSTER_SIZE.
    n_clustered: int = 0
    cluster_x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cluster_y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cluster_coef: np.ndarray = field(
        default_factory=lambda: np.zeros((0, MULTIPOLE_TERMS), complex)
    )

    @classmethod
    def empty(cls, capacity: int = 1024) -> Wake:
        z = [np.zeros(capacity) for _ in range(5)]
        return cls(*z)

    def grow(self) -> None:
        cap = 2 * self.x.shape[0]
        for name in ("x", "y", "gamma", "u_prev", "v_prev"):
            old = getattr(self, name)
            new = np.zeros(cap)
            new[: self.n] = old[: self.n]
            setattr(self, name, new)

    @property
    def active(self) -> slice:
        return slice(self.first_active, self.n)

    def total_circulation(self) -> float:
        return self.frozen_circulation + float(self.gamma[self.active].sum())

    def impulse(self) -> np.ndarray:
        """sum Gamma (y, -x) over all wake vortices (without rho)."""
        a = self.active
        g = self.gamma[a]
        return self.frozen_impulse + np.array([g @ self.y[a], -(g @ self.x[a])])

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

    def add_frozen_velocity(
        self, px: np.ndarray, py: np.ndarray, u: np.ndarray, v: np.ndarray
    ) -> None:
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

    @property
    def bound_circulation(self) -> float:
        return float(self.gamma.sum())


def shed_offset(ell: float, h: float) -> float:
    """Distance from the last collocation point to the newest wake vortex, along the tail tangent.

    The body is a lattice of node vortices (spacing ell, collocation half-way between), the wake a
    lattice of spacing h = (relative tangential speed at the tail) * dt. A uniform vortex sheet that
    crosses the trailing edge must induce no normal velocity at the last collocation point, or the
    discrete Kutta condition carries an O(1) error that does not vanish as ell -> 0 (a lumped
    sheet upstream, a finer one downstream). Summing both half-infinite lattices, the condition is

        digamma(a + 1/2) = digamma(1/2) + ln(ell / h),     offset = (a + 1/2) h,

    which gives offset = ell / 2 (the lattice simply continues) when h = ell, and offset ->
    ell exp(-euler_gamma) / 4 + h / 2 as h -> 0 (the vortex sits at the middle of the sheet
    segment shed during the step).
    """
    if h <= 1e-12 * ell:
        return ell * _SHEET_START
    target = _DIGAMMA_HALF + math.log(ell / h)
    # Solve digamma(x) = target for x = a + 1/2 > 0 (digamma is increasing there).
    x = math.exp(target) + 0.5 if target >= -0.5 else -1.0 / (target + 0.5772156649015329 - 1e-300)
    x = max(x, 1e-6)
    for _ in range(60):
        psi, psi1 = _digamma_trigamma(x)
        step = (psi - target) / psi1
        x_next = x - step if x - step > 0 else 0.5 * x
        if abs(x_next - x) <= 1e-14 * x:
            x = x_next
            break
        x = x_next
    return float(x * h)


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
        self, px: np.ndarray, py: np.ndarray, delta2: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Velocity the whole wake induces at body points: active vortices, then the frozen ones."""
        u = np.zeros(px.shape[0])
        v = np.zeros(px.shape[0])
        w, a = self.wake, self.wake.active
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
        sol = FlowSolution(t, gamma, 0.0, np.nan, np.nan, mu, zero, zero, zero, imp, np.zeros(N))
        self.history = [sol]
        self._body = body
        self._u_tail = self._fluid_velocity_at_tail(body, gamma)
        return sol

    def convect_wake(self, dt: float) -> None:
        """Move the free wake from t_n to t_n + dt (Adams-Bashforth 2; Euler for a vortex's first step)."""
        w = self.wake
        a = w.active
        if w.n == w.first_active:
            return
        u, v = self._velocities_at_wake()
        h1 = self._last_dt
        ab = 1.0 + 0.5 * dt / h1 if h1 else 1.0
        old = 0.5 * dt / h1 if h1 else 0.0
        lo, hi = w.first_active, w.n
        # The newest vortex has no previous velocity: one Euler step.
        u_prev = w.u_prev[lo:hi].copy()
        v_prev = w.v_prev[lo:hi].copy()
        has_prev = np.ones(hi - lo, dtype=bool)
        has_prev[-1] = False
        coef_new = np.where(has_prev, ab, 1.0)
        coef_old = np.where(has_prev, old, 0.0)
        w.x[a] += dt * (coef_new * u - coef_old * u_prev)
        w.y[a] += dt * (coef_new * v - coef_old * v_prev)
        w.u_prev[a] = u
        w.v_prev[a] = v

    def _velocities_at_wake(self) -> tuple[np.ndarray, np.ndarray]:
        w, a = self.wake, self.wake.active
        body, gamma = self._body, self.history[-1].gamma
        px, py = w.x[a], w.y[a]
        u = np.zeros(px.shape[0])
        v = np.zeros(px.shape[0])
        add_induced_velocity(px, py, body.x, body.y, gamma, self.delta2, u, v)
        wake_self_velocity(px, py, w.gamma[a].copy(), self.delta2, u, v)
        return u, v

    def _fluid_velocity_at_tail(self, body: BodyState, gamma: np.ndarray) -> np.ndarray:
        px, py = body.x[-1:], body.y[-1:]
        u, v = self._wake_velocity_at(px, py, self.delta2)
        add_induced_velocity(px, py, body.x, body.y, gamma, self.delta2, u, v)
        return np.array([u[0], v[0]])

    def solve(self, body: BodyState, t: float) -> FlowSolution:
        """Flow at time t for the body state given, with one new shed vortex. Changes no state."""
        N = body.panels
        prev = self.history[-1]
        h2 = t - prev.t
        ell, tx, ty, nx, ny, cx, cy, cu, cv = self._panels(body)

        # New vortex: material point shed half a step ago, carried along the tail tangent.
        q = (self._u_tail[0] - body.u[-1]) * tx[-1] + (self._u_tail[1] - body.v[-1]) * ty[-1]
        q = max(q, 0.0)  # never place it upstream onto the body
        d = shed_offset(ell[-1], h2 * q)
        x_new = cx[-1] + d * tx[-1]
        y_new = cy[-1] + d * ty[-1]

        ku, kv = influence(cx, cy, body.x[:N], body.y[:N], 0.0)
        ku_new, kv_new = influence(cx, cy, np.array([x_new]), np.array([y_new]), 0.0)
        uw, vw = self._wake_velocity_at(cx, cy)

        A = np.empty((N + 1, N + 1))
        A[:N, :N] = ku * nx[:, None] + kv * ny[:, None]
        A[:N, N] = ku_new[:, 0] * nx + kv_new[:, 0] * ny
        A[N] = 1.0
        wake_circ = self.wake.total_circulation()
        rhs = np.concatenate(((cu - uw) * nx + (cv - vw) * ny, [-wake_circ]))
        sol = np.linalg.solve(A, rhs)
        gamma = np.zeros(N + 1)
        gamma[:N] = sol[:N]
        gamma_new = -(gamma.sum() + wake_circ)  # Kelvin to round-off

        # Pressure force on each panel.
        mu = -np.cumsum(gamma[:N])
        past = self.history[-BACKWARD_ORDER:]
        weights = backward_weights(tuple(p.t for p in past) + (t,))
        dmu = weights[-1] * mu + sum(w * p.mu for w, p in zip(weights[:-1], past, strict=True))
        um = ku @ gamma[:N] + ku_new[:, 0] * gamma_new + uw
        vm = kv @ gamma[:N] + kv_new[:, 0] * gamma_new + vw
        share = 0.5 * (gamma[:-1] + gamma[1:])  # each node's vortex split over its two panels
        share[0] += 0.5 * gamma[0]  # the head node has one panel only
        slip = (um - cu) * tx + (vm - cv) * ty
        load = self.rho * (ell * dmu - slip * share)
        f_p = np.array([load @ nx, load @ ny])

        imp = self.rho * (
            np.array([gamma @ body.y + gamma_new * y_new, -(gamma @ body.x + gamma_new * x_new)])
            + self.wake.impulse()
        )
        f_i = -(
            weights[-1] * imp + sum(w * p.impulse for w, p in zip(weights[:-1], past, strict=True))
        )
        d = f_i - f_p
        along = d[0] * tx[0] + d[1] * ty[0]
        suction = np.array([along * tx[0], along * ty[0]])
        return FlowSolution(t, gamma, gamma_new, x_new, y_new, mu, f_p, f_i, suction, imp, load)

    def commit(self, body: BodyState, sol: FlowSolution) -> None:
        """Accept a solution: add its shed vortex to the wake, freeze the far wake, keep history."""
        w = self.wake
        if w.n == w.x.shape[0]:
            w.grow()
        w.x[w.n], w.y[w.n], w.gamma[w.n] = sol.x_new, sol.y_new, sol.gamma_new
        w.n += 1
        self._last_dt = sol.t - self.history[-1].t
        self.history = self.history[-BACKWARD_ORDER + 1 :] + [sol] if BACKWARD_ORDER > 1 else [sol]
        self._body = body
        self.t = sol.t
        self._freeze_far_wake(body)
        self._u_tail = self._fluid_velocity_at_tail(body, sol.gamma)

    _last_dt: float | None = None

    def _freeze_far_wake(self, body: BodyState) -> None:
        w = self.wake
        limit = body.x[-1] - self.wake_cutoff
        i = w.first_active
        while i < w.n - 1 and w.x[i] < limit:
            w.frozen_circulation += w.gamma[i]
            w.frozen_impulse += (w.gamma[i] * w.y[i], -w.gamma[i] * w.x[i])
            i += 1
        w.first_active = i
        w.cluster_frozen(body.x[-1], body.y[-1])

    def total_circulation(self) -> float:
        """Bound plus all wake circulation at the last committed time (zero by Kelvin)."""
        return self.history[-1].bound_circulation + self.wake.total_circulation()
