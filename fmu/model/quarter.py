"""The quarter lattice: lumped vortices at the quarter points of N equal elements of the spine, no
penetration at their three-quarter points, and a wake that continues the lattice. It converges at
second order in 1/N (docs/MODEL.md, "Body lattice"; the study in docs/BENCHMARKS.md).

Why this arrangement. A lumped vortex at the quarter point of each element with collocation at its
three-quarter point (the 1/4-3/4 rule) reproduces a flat plate's steady lift exactly for any N. In
unsteady flow the lattice stays second order only if the body sees the wake as the lattice's own
continuation: elements of the same length h = L/N behind the trailing edge, each lumped at its
quarter point. Measured on a heaving plate (a planar prototype of this scheme): with the wake's
point vortices spaced U dt instead (any shed fraction, any dt), or a continuous sheet, the lift
converged at half order; with the near wake on the lattice but the far wake at the sheet's own
centres, at first order (the far wake's dipole is then off by h/4 per element, O(h) in all).

Wake. The sheet leaves the trailing edge along its tangent at the relative tangential speed q of the
fluid there; lam(t) = int q dt is the sheet length shed so far and G(t) the bound circulation (the
shed circulation is G(0) - G(t), by Kelvin). The wake's dynamics is Lagrangian: the sheet shed
during a step becomes one free point vortex (its circulation, released at the middle of that sheet
along the edge's tangent), convected by the flow, frozen beyond ``wake_cutoff`` (wake.py). What the
body sees of the active (unfrozen) wake is its lattice view: elements of length h counted from the
edge along the shed sheet; element m holds the sheet shed while lam ran over [lam - (m + 1) h, lam -
m h], W_m = G(lam - (m + 1) h) - G(lam - m h) (G interpolated in lam through the history, cubic),
lumped at its quarter point, located on the wake's own chain (the edge, then the free vortices by
the sheet length at which each was shed, interpolated linearly), with the exact kernel outside a
solid-body core of h/4 that only a wake coming back onto the body enters
(quarter_solve.CORE_FRACTION). The frozen wake is seen as it is (its vortices, their multipole
summaries). Measured: a lattice view that stops a few elements behind the edge (the far wake then
seen as its own vortices, at their centres or a quarter element ahead) leaves first order, or worse
where the wake's wavelength is a few elements; over the whole active wake, second order.

Forces (quarter_solve.py). The vortex impulse's rate, F = -d/dt rho sum Gamma (y, -x) over the bound
vortices, the wake's lattice view and the frozen wake (backward differences as panel.py's, plus the
frozen wake's missing drift), is the total force; its lateral component is accurate, its axial one,
a small difference of the wake's lateral positions, is not (measured on a towed wave swimmer at
A* = 0.005: 50 % off at 80 elements). The leading-edge suction is the in-plane Kutta-Joukowski force
on the bound vortices, rho sum Gamma_j w_j along the head tangent, with w_j the normal relative
velocity at vortex j: its bound-induced part exactly, the rest (wake and body motion) interpolated
from the collocation points, where no penetration makes it minus the bound-induced part (measured:
second order; the rest taken at the vortices themselves gives first order). The paper's force, the
pressure normal to the spine: the potential jump's rate integrated exactly against the normal and
the Kutta-Joukowski term at each vortex, rho sum_k [-dGamma_k/dt R(P_TE - P_k) - V_k Gamma_k n_k]
(R a quarter turn, V_k the relative tangential velocity), plus the load at the junction with the
wake along the trailing edge's normal that makes its lateral component the impulse's less the
suction's (without it the pressure force converges at first order: the lattice's junction with
its wake is where the discrete Bernoulli integral and the impulse part).
"""

from __future__ import annotations

import math

import numpy as np

from .panel import BACKWARD_ORDER, WAKE_ORDER, BodyState, Dynamics, FlowSolution, backward_weights
from .quarter_kernels import deformation_power as power_kernel
from .quarter_kernels import pressure_moment as moment_kernel
from .quarter_solve import View, _Step, solve
from .vortex import add_induced_velocity, influence
from .wake import Steps, Wake

HISTORY_POINTS = 4  # the bound circulation history is interpolated in lam through this many points
MAX_VIEW_ELEMENTS = 1e6  # a lattice view longer than this many elements means the state went wrong


def quarter_stations(panels: int) -> tuple[float, ...]:
    """The arc lengths (fractions of L) where the quarter lattice needs the spine: the head, then per
    element its quarter point (a vortex) and its three-quarter point (collocation), then the tail."""
    inner = [(j + f) / panels for j in range(panels) for f in (0.25, 0.75)]
    return (0.0, *inner, 1.0)


class QuarterFlow:
    """The fluid side of the quarter lattice (module docstring), driven like panel.VortexFlow: start
    once, then per step convect_wake, solve (as often as the coupling needs; it changes nothing) and
    commit. ``body`` states are given at :func:`quarter_stations` with their tangents."""

    needs_tangents = True
    start_from_prediction = True  # the coupling starts from the predicted velocity (Simulation._coupled_step)

    def __init__(self, length: float, density: float, vortex_core: float, wake_cutoff: float, panels: int):
        self.length = length
        self.rho = density
        self.delta2 = vortex_core**2
        self.wake_cutoff = wake_cutoff
        self.panels = panels
        self.h = length / panels
        self.stations = quarter_stations(panels)
        self.wake = Wake.empty()
        self.history: list[FlowSolution] = []
        self.body: BodyState | None = None
        self._lam = np.zeros(0)  # shed sheet length at the committed times (m)
        self._G = np.zeros(0)  # bound circulation at the committed times (m^2/s)
        # Per wake vortex, the sheet length shed when its sheet began (vortex i covers
        # [_shed_from[i], _shed_from[i + 1]]) and at its middle: where it sits on the wake's chain.
        self._shed_from = np.zeros(1024)
        self._shed_mid = np.zeros(1024)
        self._u_tail = np.zeros(2)
        self.step_cache: _Step | None = None  # the current step's shared part (quarter_solve.prepare)
        self._last_dt: float | None = None
        self._last_dt2: float | None = None
        self.t = 0.0

    # -- the lattice's points ----------------------------------------------------------------------
    @staticmethod
    def vortices(body: BodyState) -> tuple[np.ndarray, np.ndarray]:
        return body.x[1:-1:2], body.y[1:-1:2]

    @property
    def committed_body(self) -> BodyState:
        if self.body is None:
            raise RuntimeError("the flow has not started: no committed body state")
        return self.body

    @property
    def committed_bound_circulation(self) -> float:
        """G at the last committed time (0 at the start: Kelvin, its trailing-edge vortex included)."""
        return float(self._G[-1])

    @staticmethod
    def _normals(body: BodyState) -> tuple[np.ndarray, np.ndarray]:
        """Unit normals n = z x t at every station (t: the tangent, head to tail)."""
        assert body.tx is not None and body.ty is not None, "the quarter lattice needs the tangents"
        return -body.ty, body.tx

    # -- the three verbs of a step -----------------------------------------------------------------
    def start(
        self, body: BodyState, t: float = 0.0, mass: np.ndarray | None = None, lateral_free: bool = True
    ) -> FlowSolution:
        """Impulsive start: the non-circulatory flow (no wake, total circulation zero), with a vortex
        at the trailing edge besides the lattice's (Kelvin with no Kutta condition); with ``mass``
        the reference velocity jumps so that the start conserves momentum (as panel.VortexFlow)."""
        self.t = t
        N = self.panels
        nx, ny = self._normals(body)
        xv, yv = np.append(body.x[1:-1:2], body.x[-1]), np.append(body.y[1:-1:2], body.y[-1])
        ku, kv = influence(body.x[2:-1:2], body.y[2:-1:2], xv, yv, 0.0)
        cnx, cny = nx[2:-1:2], ny[2:-1:2]
        m = N + 3 if mass is not None else N + 1
        A = np.zeros((m, m))
        rhs = np.zeros(m)
        A[:N, : N + 1] = ku * cnx[:, None] + kv * cny[:, None]
        A[N, : N + 1] = 1.0
        rhs[:N] = body.u[2:-1:2] * cnx + body.v[2:-1:2] * cny
        if mass is not None:
            A[:N, N + 1], A[:N, N + 2] = -cnx, -cny
            A[N + 1, : N + 1], A[N + 1, N + 1] = self.rho * yv, mass[0]
            A[N + 2, : N + 1], A[N + 2, N + 2] = -self.rho * xv, mass[1]
            if not lateral_free:
                A[N + 2] = 0.0
                A[N + 2, N + 2] = 1.0
        z = np.linalg.solve(A, rhs)
        gamma = z[: N + 1].copy()
        gamma[N] = -gamma[:N].sum()  # Kelvin to round-off
        velocity = None
        if mass is not None:
            velocity = z[N + 1 : N + 3].copy()
            body = BodyState(body.x, body.y, body.u + velocity[0], body.v + velocity[1], body.tx, body.ty)
        zero = np.zeros(2)
        sol = FlowSolution(
            t=t,
            gamma=gamma[:N],
            gamma_new=float(gamma[N]),  # the trailing-edge vortex of the start
            x_new=float(body.x[-1]),
            y_new=float(body.y[-1]),
            mu=0.25 * np.append(0.0, -np.cumsum(gamma[:N])[:-1]) - 0.75 * np.cumsum(gamma[:N]),
            force_pressure=zero,
            force_impulse=zero,
            suction=zero,
            impulse=self.rho * np.array([gamma @ yv, -(gamma @ xv)]),
            panel_load=np.zeros(N),
            slip=None,
            velocity=velocity,
            body_impulse=self.rho * np.array([gamma @ yv, -(gamma @ xv)]),
            bound_total=0.0,
            tail_term=np.zeros(2),
        )
        self.history = [sol]
        self.body = body
        self._lam, self._G = (
            np.zeros(1),
            np.zeros(1),
        )  # Kelvin: the start's circulation, its TE vortex in, is 0
        self._u_tail = self._fluid_velocity_at_tail(body, sol)
        return sol

    def convect_wake(self, dt: float) -> None:
        """Move the free wake by dt with Adams-Bashforth (as panel.VortexFlow.convect_wake)."""
        w = self.wake
        f = w.free
        if f.stop <= f.start:
            return
        u, v = self._velocities_at_free_wake()
        w.convect(u, v, Steps(dt, self._last_dt or 0.0, self._last_dt2 or 0.0, WAKE_ORDER))

    def _velocities_at_free_wake(self) -> tuple[np.ndarray, np.ndarray]:
        w, a, f = self.wake, self.wake.active, self.wake.free
        sol, body = self.history[-1], self.committed_body
        px, py = w.x[f], w.y[f]
        u, v = np.zeros(px.shape[0]), np.zeros(px.shape[0])
        xv, yv, g = self._bound(body, sol)
        add_induced_velocity(px, py, xv, yv, g, self.delta2, u, v)
        add_induced_velocity(px, py, w.x[a], w.y[a], w.gamma[a], self.delta2, u, v)
        return u, v

    def _bound(self, body: BodyState, sol: FlowSolution) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The bound vortices of a committed solution (at the start, with its trailing-edge vortex)."""
        xv, yv = self.vortices(body)
        if sol.lam is None:  # the start
            return np.append(xv, body.x[-1]), np.append(yv, body.y[-1]), np.append(sol.gamma, sol.gamma_new)
        return xv, yv, sol.gamma

    def _fluid_velocity_at_tail(self, body: BodyState, sol: FlowSolution) -> np.ndarray:
        px, py = body.x[-1:], body.y[-1:]
        u, v = np.zeros(1), np.zeros(1)
        w = self.wake
        add_induced_velocity(px, py, w.x[w.active], w.y[w.active], w.gamma[w.active], self.delta2, u, v)
        w.add_frozen_velocity(px, py, u, v)
        xv, yv, g = self._bound(body, sol)
        add_induced_velocity(px, py, xv, yv, g, self.delta2, u, v)
        return np.array([u[0], v[0]])

    def solve(self, body: BodyState, t: float, dynamics: Dynamics | None = None) -> FlowSolution:
        """Flow at time t for the body state given (quarter_solve.py). Changes no state."""
        return solve(self, body, t, dynamics)

    def commit(self, body: BodyState, sol: FlowSolution) -> None:
        """Accept a solution: the sheet shed during the step becomes a free vortex at its middle; freeze
        the far wake; keep the history."""
        assert sol.lam is not None
        w = self.wake
        w.append(sol.gamma_new)
        w.x[w.n - 1], w.y[w.n - 1] = sol.x_new, sol.y_new
        if w.n > self._shed_from.shape[0]:
            self._shed_from = np.concatenate((self._shed_from, np.zeros_like(self._shed_from)))
            self._shed_mid = np.concatenate((self._shed_mid, np.zeros_like(self._shed_mid)))
        self._shed_from[w.n - 1] = self._lam[-1]
        self._shed_mid[w.n - 1] = 0.5 * (self._lam[-1] + sol.lam)
        self._lam = np.append(self._lam, sol.lam)
        self._G = np.append(self._G, float(sol.gamma.sum()))
        self._last_dt2 = self._last_dt
        self._last_dt = sol.t - self.history[-1].t
        self.history = self.history[-BACKWARD_ORDER + 1 :] + [sol]
        self.body = body
        self.t = sol.t
        self.step_cache = None
        w.freeze_beyond(body.x[-1] - self.wake_cutoff, body.x[-1], body.y[-1], self.delta2)
        self._u_tail = self._fluid_velocity_at_tail(body, sol)

    def total_circulation(self) -> float:
        """Bound and wake circulation at the last committed time (zero by Kelvin)."""
        sol = self.history[-1]
        start = sol.gamma_new if sol.lam is None else 0.0  # the start's trailing-edge vortex
        return float(sol.gamma.sum()) + start + self.wake.total_circulation()

    def deformation_power(self, sol: FlowSolution, velocity: np.ndarray) -> float:
        """Power the body spends on its deformation, W/m: P = -int Delta p w ds, w = n . (v - (U, V))
        the spine's normal velocity relative to the reference point, with the lattice's pressure
        jump Delta p = rho (d mu/dt + V d mu/ds) and junction load (quarter_solve.py), each where it
        acts. mu is constant between the vortices (mu_k = -sum_{j <= k} Gamma_j behind vortex k), so
        its rate weighs the integral of w over [s_k, s_(k+1)] (the last interval up to the edge):
        Simpson over vortex, collocation point and next vortex (h/2 apart); on the last 3h/4, the
        rule exact for quadratics through vortex, collocation point and edge, h (3 w_v + 9 w_c) / 16
        (the edge's weight is 0). The Kutta-Joukowski load -rho V_k Gamma_k acts at vortex k, the
        junction load at the edge. Zero at the start (nothing solved with a history)."""
        return self._on_loads(power_kernel, sol, velocity)

    def pressure_moment(self, sol: FlowSolution, point: np.ndarray) -> float:
        """Moment of the pressure loads about ``point`` (x, y), N m/m, counter-clockwise positive (nose-up
        for the head at +x): M = int (r - point) x Delta p n ds with the lattice's loads where they act
        (as deformation_power): the rate of mu_k over [s_k, s_(k+1)] with its lever arm integrated
        exactly (a uniform load's moment over a stretch from r_a to r_b is Delta p (|r_b - point|^2 -
        |r_a - point|^2) / 2, whatever the stretch's shape), the Kutta-Joukowski load at vortex k, the
        junction load at the edge. Zero at the start (nothing solved with a history)."""
        return self._on_loads(moment_kernel, sol, point)

    def _on_loads(self, kernel, sol: FlowSolution, ref: np.ndarray) -> float:
        """``kernel`` (quarter_kernels' power or moment) of the solution's loads (:meth:`_loads`) and
        ``ref`` (the reference velocity, or the moment's point); 0 at the start (no loads)."""
        loads = self._loads(sol)
        if loads is None:
            return 0.0
        stations, gamma, tangential, load, force = loads
        ref = np.asarray(ref, dtype=float)
        return float(kernel(stations, ref, gamma, tangential, load, force, self.rho, self.h))

    def _loads(
        self, sol: FlowSolution
    ) -> tuple[tuple, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """What the power and moment kernels take of a solution: (the committed body's stations x, y,
        u, v, tx, ty; gamma, the tangential velocities at the vortices, the element loads, the pressure
        force); None at the start (no load: nothing solved with a history)."""
        load = np.asarray(sol.panel_load, dtype=float)
        if not load.any():
            return None
        b = self.committed_body
        assert b.tx is not None and b.ty is not None, "the quarter lattice needs the tangents"
        stations = (b.x, b.y, b.u, b.v, b.tx, b.ty)
        return stations, sol.gamma, sol.lagged_tangential(self.panels), load, sol.force_pressure

    # -- the shed sheet's history and the wake's lattice view ----------------------------------------
    def bound_circulation_at(self, lam: np.ndarray, lam_now: float) -> tuple[np.ndarray, np.ndarray]:
        """G at shed lengths ``lam`` (array) as (const, coef): G = const + coef * G_now, by Lagrange
        interpolation through the HISTORY_POINTS nearest of the committed (lam, G) and the current
        (lam_now, G_now); G = 0 before the start (lam <= 0)."""
        from .quarter_kernels import history_at

        return history_at(np.append(self._lam, lam_now), self._G, np.ascontiguousarray(lam), HISTORY_POINTS)

    def wake_view(self, body: BodyState, dt: float) -> View:
        """The lattice view of the active wake for a step of dt ending at the body state given, with
        the sheet shed during the step (module docstring)."""
        tx, ty = body.tx[-1], body.ty[-1]  # type: ignore[index]
        q = (self._u_tail[0] - body.u[-1]) * tx + (self._u_tail[1] - body.v[-1]) * ty
        # The sheet never goes upstream onto the body, and always off it: the floor (a thousandth of an
        # element a step) only keeps the shed lengths increasing where the edge sees no outflow (a
        # tethered swimmer's), so that the history stays a function of lam.
        q = max(q, 1e-3 * self.h / dt)
        lam = float(self._lam[-1] + q * dt)
        w = self.wake
        a = w.free
        oldest = float(self._shed_from[a.start]) if a.stop > a.start else float(self._lam[-1])
        span = (lam - oldest) / self.h
        if not span < MAX_VIEW_ELEMENTS:  # NaN included: a state gone wrong, reported by the runner
            raise FloatingPointError(f"the wake's lattice view would have {span:.3g} elements")
        m = max(int(math.ceil(span - 1e-9)), 1) if lam > oldest else 0
        edges = np.maximum(lam - self.h * np.arange(m + 1), oldest)
        const, coef = self.bound_circulation_at(edges, lam)
        quarter = edges[:-1] - 0.25 * (edges[:-1] - edges[1:])  # where each element is lumped
        # The wake's chain by shed length (ascending): its free vortices, then the trailing edge.
        chain = np.append(self._shed_mid[a], lam)
        cx = np.append(w.x[a], body.x[-1])
        cy = np.append(w.y[a], body.y[-1])
        return View(
            w_const=const[1:] - const[:-1],
            w_coef=coef[1:] - coef[:-1],
            x=np.interp(quarter, chain, cx),
            y=np.interp(quarter, chain, cy),
            lam=lam,
            shed_length=q * dt,
        )

    # -- small helpers shared with the solve ---------------------------------------------------------
    @staticmethod
    def backward(past: list[FlowSolution], t: float) -> np.ndarray:
        return backward_weights(tuple(p.t for p in past) + (t,))

    @staticmethod
    def interpolate_to_vortices(values: np.ndarray) -> np.ndarray:
        """Values at the collocation points (j + 3/4) h -> at the vortices (j + 1/4) h: the mean of the
        two neighbours, linearly extrapolated at the head."""
        out = np.empty_like(values)
        out[1:] = 0.5 * (values[:-1] + values[1:])
        out[0] = 1.5 * values[0] - 0.5 * values[1] if values.shape[0] > 1 else values[0]
        return out
