"""Unsteady panel method: constant-strength doublet panels on the spine, a free point-vortex wake.

Conventions (SI, per unit span). Circulations are counter-clockwise positive. Along the spine the
unit tangent t points from head to tail and the panel normal is n = z x t ("upper" side = +n).

Doublets as node vortices. Panel j (nodes j -> j+1) carries the potential jump
mu_j = phi(+n side) - phi(-n side). A constant doublet panel is two opposite point vortices at its
ends, so the spine is a row of node vortices Gamma_k = mu_(k-1) - mu_k, with mu_(-1) = 0 ahead of the
head. Kutta: the first wake panel continues the last body panel's doublet, so the tail node carries
no vortex and the shed circulation appears as one new wake vortex per step. The body unknowns are
Gamma_0 .. Gamma_(N-1); mu_j = -sum_(k<=j) Gamma_k and the bound circulation is -mu_(N-1).

One step (t_n -> t_(n+1)):
1. convect the free wake with Adams-Bashforth (order WAKE_ORDER) from the velocities at t_n
   (desingularised kernel);
2. shed the circulation of the step (Kelvin), by one of two schemes (``shedding``):
   - "segment" (default): a uniform vortex segment along the tail tangent, of length (relative
     tangential fluid speed at the tail) * dt, starting where the lattice consistency condition of
     :func:`shed_segment` puts it; the collocation points feel it as a segment (integrated
     exactly), everything else as a point vortex at its centre, which it becomes after the step.
     Vortices still upstream of the tail node ("attached") ride with the tail, one segment length
     further per step, until they pass it;
   - "point" (the paper's, the classic unsteady panel method's): one point vortex, free at once,
     on the trailing edge's path of the step, POINT_SHED_FRACTION of the way back from its new
     position to its old one;
3. solve no-penetration at the N collocation points plus Kelvin (total circulation zero) for the N
   body vortices and the new one;
4. forces: pressure jump delta_p = rho (D mu/Dt + (v_mean - v_sheet).t d(mu)/ds) on each panel (the
   paper's force, normal to the panels), with D mu/Dt by backward differences of order
   BACKWARD_ORDER; the leading-edge suction, the in-plane Kutta-Joukowski force on the node
   vortices (:func:`bound_vortex_force`), along the head tangent; and the vortex-impulse force
   F = -d/dt rho sum Gamma (y, -x) over body and wake, an independent check of the total.

Why the suction is not the impulse force minus the pressure force. In continuous time and with the
exact kernel the two agree: d/dt of the wake impulse is sum Gamma_w (v_w, -u_w), whose wake-wake
part cancels pair by pair and whose body-wake part is, by action and reaction, minus the wake's
velocity at the node vortices times their circulation, so the impulse force is a normal force per
panel plus the Kutta-Joukowski force on the node vortices; the latter's in-plane part is the
suction. It is taken here along the head tangent, where the continuum concentrates it (on a heaving
plate of 20 to 80 panels, 84 to 85 % of it is on the head node). The discrete impulse route instead
differences the wake's positions, so it inherits the near wake's time-integration error (each young
vortex's velocity changes on the time scale dt as the lattice at the trailing edge grows by one
vortex a step) and the desingularised kernel's (body-on-wake velocities smoothed over vortex_core).
Measured on a heaving plate at k = 2 (h0/b = 0.005, 80 panels), it converges at first order in dt
(-3.3, -1.8, -1.0, -0.6 % from Garrick at T/80 .. T/640 with a 1e-5 c core) towards a core-dependent
limit (about -6 % with 0.02 c), while the node-vortex suction is -1.03, -1.12, -1.15, -1.15, -1.15 %
from T/40 to T/640 with a 0.02 c core (a 0.002 c core changes it by < 1e-6 of Garrick's value): what
remains is the lattice's first-order error in 1/N (-3.9, -2.2, -1.1, -0.6 % at 20, 40, 80, 160
panels). The impulse force stays recorded, as the check of the total.

Far wake: see wake.py (vortices more than ``wake_cutoff`` behind the tail are frozen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .lattice import Motion, Onset, Shed, Spine, panel_solve, shed_segment
from .vortex import add_induced_velocity, bound_vortex_force, influence, segment_velocity
from .wake import Steps, Wake

_ZERO2 = np.zeros(2)
# Time derivatives of the doublets, the impulse and the body motion: backward differences through
# this many past solutions (order 4). The thrust is a small difference of large lateral forces, so
# the derivative's phase error matters: BDF2 moved the towed thrust by 4 % at 20 steps/period.
# Wake convection: Adams-Bashforth of this order.
BACKWARD_ORDER = 4
WAKE_ORDER = 3
# Point shedding: the new vortex sits this fraction of the trailing edge's last displacement behind
# it. It is the lumped vortex of the wake element swept during the step, and the lumped-vortex rule
# puts an element's vortex at its quarter point, the rule the body lattice obeys too (each node
# vortex sits a quarter panel behind the leading edge of its equivalent lumped-vortex element: the
# node vortices with midpoint collocation are the 1/4-3/4 lattice of a plate shifted by L/(4N)).
# Katz & Plotkin (Low-Speed Aerodynamics, ch. 13) recommend 0.2 to 0.3.
POINT_SHED_FRACTION = 0.25
SHEDDING_SCHEMES = ("segment", "point")


@dataclass
class BodyState:
    """The spine's stations in the inertial frame at one instant: positions (m) and velocities (m/s),
    and the unit tangent (head to tail) where the lattice needs it (None: the node lattice, whose
    stations are its nodes)."""

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    tx: np.ndarray | None = None
    ty: np.ndarray | None = None

    @property
    def panels(self) -> int:
        return self.x.shape[0] - 1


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
    force_impulse: np.ndarray  # (Fx, Fy), N/m: total force from the vortex impulse (a check)
    suction: np.ndarray  # leading-edge suction (in-plane force on the node vortices), along the
    # head tangent, N/m
    impulse: np.ndarray  # rho sum Gamma (y, -x), kg/s per span
    panel_load: np.ndarray  # delta_p * panel length, N/m, per panel (along n)
    slip: np.ndarray | None = None  # (v_mean - v_sheet) . t at the collocation points, m/s
    velocity: np.ndarray | None = None  # (U, V) of the reference point, when solved for
    # Segment shedding: the attached near wake after this step (oldest first, the new vortex last):
    # distances past the last collocation point, positions, and the distance of the tail node.
    # None with point shedding (the new vortex is free at once).
    attached_xi: np.ndarray | None = None
    attached_x: np.ndarray | None = None
    attached_y: np.ndarray | None = None
    tail_xi: float = 0.0
    # What a coupling iteration lags from the previous one (Dynamics.lagged): the node lattice's slip
    # velocities, the quarter lattice's suction.
    lagged: np.ndarray | None = None
    # Quarter lattice (None for the node lattice): the shed sheet's length so far (m), and the terms
    # of its force differenced in time: the bound vortices' impulse (kg/s per span), the bound
    # circulation (m^2/s) and G (t_y, -t_x) at the edge (quarter_solve.py).
    lam: float | None = None
    body_impulse: np.ndarray | None = None
    bound_total: float = 0.0
    tail_term: np.ndarray | None = None

    @property
    def bound_circulation(self) -> float:
        return float(self.gamma.sum())

    def lagged_tangential(self, n: int) -> np.ndarray:
        """The quarter lattice's tangential velocities at its n vortices in ``lagged`` (zeros if none)."""
        if self.lagged is not None and self.lagged.shape[0] == n + 3:
            return self.lagged[3:]
        return np.zeros(n)


@dataclass
class Dynamics:
    """Newton's law for the reference point of a free swimmer, as extra rows of the flow's system.

    M dU/dt = F_pressure + extra_force + F_drag, with dU/dt by the same backward differences as the
    doublets (w_now U + velocity_history, velocity_history = sum of the past terms), the drag
    linearised about the iterate (drag_force + drag_slope (U - U_iterate), x only), the slip velocity
    of the pressure term taken from the previous iterate, and extra_force (the leading-edge suction,
    when selected) lagged the same way. The simulation iterates the solve to a fixed point, which
    makes all of it implicit.
    """

    mass: np.ndarray  # (M_x, M_y), kg/m: the inertia of the reference point along x and y
    velocity_history: np.ndarray
    velocity_iterate: np.ndarray  # (U, V) the body state's node velocities include, m/s
    drag_force: float
    drag_slope: float
    extra_force: np.ndarray
    lagged: np.ndarray | None = None  # the previous iterate's lagged terms (FlowSolution.lagged)
    lateral_free: bool = True  # False: V = 0 (a plate whose heave is prescribed)
    # The step's predicted velocity (the extrapolation that placed the body), the same in every
    # iteration: what the quarter lattice's shared part of a step is computed with.
    velocity_predicted: np.ndarray | None = None


@dataclass
class _Placement:
    """Where this step's shed element goes (:meth:`VortexFlow._shed`): the element, and with segment
    shedding the attached near wake after the step (oldest first, the new element last: distances
    past the last collocation point and positions; None with point shedding) and the tail's tangent
    (ex, ey), its length and its collocation point (cx, cy)."""

    element: Shed
    xi: np.ndarray | None
    x: np.ndarray | None
    y: np.ndarray | None
    attached: int  # how many earlier vortices are still attached
    ex: float
    ey: float
    ell: float

    @property
    def attached_x(self) -> np.ndarray | None:
        return None if self.x is None else self.x[: self.attached]

    @property
    def attached_y(self) -> np.ndarray | None:
        return None if self.y is None else self.y[: self.attached]


def backward_weights(times: tuple[float, ...]) -> np.ndarray:
    """Weights w_i with f'(t_last) ~ sum_i w_i f(t_i) (see _backward_weights); cached by the
    normalised step pattern, which is the same for every step of a uniform run."""
    h = times[-1] - times[-2]
    key = tuple(round((t - times[-1]) / h, 12) for t in times)
    return _unit_backward_weights(key) / h


@lru_cache(maxsize=256)
def _unit_backward_weights(times: tuple[float, ...]) -> np.ndarray:
    w = _backward_weights(times)
    w.setflags(write=False)
    return w


def _backward_weights(times: tuple[float, ...]) -> np.ndarray:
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
    for every velocity felt by wake vortices), ``wake_cutoff`` (m behind the tail), ``shedding``
    ("segment" or "point", see the module docstring).
    Drive it with :meth:`start` once, then per step :meth:`convect_wake`, :meth:`solve` (as often as
    a coupling iteration needs; it changes nothing) and :meth:`commit`. Its body states are given at
    the spine's N + 1 nodes (``stations`` None), without tangents.
    """

    needs_tangents = False
    stations: tuple[float, ...] | None = None
    start_from_prediction = False  # the coupling starts from the last velocity (Simulation._coupled_step)

    def __init__(
        self,
        length: float,
        density: float,
        vortex_core: float,
        wake_cutoff: float,
        shedding: str = "segment",
    ):
        if shedding not in SHEDDING_SCHEMES:
            raise ValueError(f"shedding = {shedding!r}; allowed: {', '.join(SHEDDING_SCHEMES)}")
        self.length = length
        self.rho = density
        self.delta2 = vortex_core**2
        self.wake_cutoff = wake_cutoff
        self.shedding = shedding
        self.wake = Wake.empty()
        self.history: list[FlowSolution] = []  # the last BACKWARD_ORDER committed solutions
        self._u_tail = np.zeros(2)  # fluid velocity at the tail at the last committed time
        self.body: BodyState | None = None  # the body state of the last committed solution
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

    def _stacks(self) -> tuple[np.ndarray, np.ndarray]:
        """Doublets and impulses of the committed history, one row each (for backward differences)."""
        if self._stack_key != len(self.history) or self._stack_t != self.history[-1].t:
            self._mu_stack = np.array([p.mu for p in self.history[-BACKWARD_ORDER:]])
            self._imp_stack = np.array([p.impulse for p in self.history[-BACKWARD_ORDER:]])
            self._stack_key, self._stack_t = len(self.history), self.history[-1].t
        return self._mu_stack, self._imp_stack

    _stack_key: int = -1
    _stack_t: float = math.nan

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
    def start(
        self,
        body: BodyState,
        t: float = 0.0,
        mass: np.ndarray | None = None,
        lateral_free: bool = True,
    ) -> FlowSolution:
        """Impulsive start: the non-circulatory flow (no wake, total circulation zero, no Kutta).

        With ``mass`` = (M_x, M_y) (a free swimmer), the reference velocity jumps too, so that the impulsive
        start conserves momentum: M (U0 - U_before, V0) + fluid impulse = 0, where ``body.u,
        body.v`` hold the velocities before the start (a straight body moving along itself had no
        fluid impulse). The solution's ``velocity`` holds (U0, V0).
        """
        self.t = t
        N = body.panels
        ell, tx, ty, nx, ny, cx, cy, cu, cv = self._panels(body)
        ku, kv = influence(cx, cy, body.x, body.y, 0.0)
        free = mass is not None
        m = N + 3 if free else N + 1
        A = np.zeros((m, m))
        rhs = np.zeros(m)
        A[:N, : N + 1] = ku * nx[:, None] + kv * ny[:, None]
        A[N, : N + 1] = 1.0
        rhs[:N] = cu * nx + cv * ny
        velocity = None
        if mass is not None:
            # The body velocities given include the reference velocity before the start; the
            # unknown jump (dU, dV) adds to them.
            A[:N, N + 1] = -nx
            A[:N, N + 2] = -ny
            A[N + 1, : N + 1] = self.rho * body.y  # M dU + rho sum Gamma y = 0
            A[N + 1, N + 1] = mass[0]
            A[N + 2, : N + 1] = -self.rho * body.x  # M dV - rho sum Gamma x = 0
            A[N + 2, N + 2] = mass[1]
            if not lateral_free:
                A[N + 2] = 0.0
                A[N + 2, N + 2] = 1.0
        z = np.linalg.solve(A, rhs)
        gamma = z[: N + 1].copy()
        gamma[N] = -gamma[:N].sum()  # Kelvin to round-off
        if mass is not None:
            velocity = z[N + 1 : N + 3].copy()
            body = BodyState(body.x, body.y, body.u + velocity[0], body.v + velocity[1])
        mu = -np.cumsum(gamma[:N])
        imp = self.rho * np.array([gamma @ body.y, -(gamma @ body.x)])
        zero = np.zeros(2)
        sol = FlowSolution(
            t=t,
            gamma=gamma,
            gamma_new=0.0,
            x_new=np.nan,
            y_new=np.nan,
            mu=mu,
            force_pressure=zero,
            force_impulse=zero,
            suction=zero,
            impulse=imp,
            panel_load=np.zeros(N),
            slip=np.zeros(N),
            velocity=velocity,
        )
        self.history = [sol]
        self.body = body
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
        w.convect(u, v, Steps(dt, self._last_dt or 0.0, self._last_dt2 or 0.0, WAKE_ORDER))

    def _velocities_at_free_wake(self) -> tuple[np.ndarray, np.ndarray]:
        w, a, f = self.wake, self.wake.active, self.wake.free
        body, gamma = self.committed_body, self.history[-1].gamma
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

    def solve(self, body: BodyState, t: float, dynamics: Dynamics | None = None) -> FlowSolution:
        """Flow at time t for the body state given, with one new shed element. Changes no state.

        The named steps: place the shed element (:meth:`_shed`), the wake's velocity at the body
        (:meth:`_wake_at_body`), the linear system (:func:`.lattice.panel_solve`), then the
        suction (:meth:`_suction`) and the impulse force (:meth:`_impulse_force`). With
        ``dynamics`` the velocity (U, V) of the reference point is an unknown too, closed by
        Newton's law (see :class:`Dynamics`); ``body.u, body.v`` then hold the shape velocities plus
        ``dynamics.velocity_iterate``, which only serves the placement of the shed element.
        """
        past = self.history[-BACKWARD_ORDER:]
        weights = backward_weights(tuple(p.t for p in past) + (t,))
        w_now = weights[-1]
        mu_stack, imp_stack = self._stacks()
        place = self._shed(body, t - past[-1].t)
        wake_u, wake_v, frozen_u, frozen_v = self._wake_at_body(body, place)
        N = body.panels
        onset = Onset(
            wake_u[:N], wake_v[:N], self.wake.total_circulation(), w_now, weights[:-1] @ mu_stack, self.rho
        )
        motion = self._motion(dynamics, past[-1].slip if past[-1].slip is not None else np.zeros(N))
        sol = panel_solve(Spine(body.x, body.y, body.u, body.v), place.element, onset, motion)
        moved = (sol.velocity[0] - motion.guess_u, sol.velocity[1] - motion.guess_v)  # 0 when towed
        suction = self._suction(body, place, wake_u[N:], wake_v[N:], sol.gamma, sol.gamma_new, moved)
        impulse, force_impulse = self._impulse_force(
            body, place, sol.gamma, sol.gamma_new, weights, imp_stack
        )
        g = sol.gamma[:N]
        # Frozen vortices act on the body but no longer move: their impulse misses the drift the
        # body would give them, which by action and reaction (exact kernel) is minus the frozen
        # wake's force on the node vortices. Put it back, so that a freeze shifts no force.
        force_impulse += self.rho * np.array([g @ frozen_v, -(g @ frozen_u)])
        return FlowSolution(
            t=t,
            gamma=sol.gamma,
            gamma_new=sol.gamma_new,
            x_new=place.element.x,
            y_new=place.element.y,
            mu=sol.mu,
            force_pressure=sol.force,
            force_impulse=force_impulse,
            suction=suction,
            impulse=impulse,
            panel_load=sol.load,
            slip=sol.slip,
            lagged=sol.slip,
            velocity=sol.velocity if dynamics is not None else None,
            attached_xi=place.xi,
            attached_x=place.x,
            attached_y=place.y,
            tail_xi=0.5 * place.ell,
        )

    def _shed(self, body: BodyState, h: float) -> _Placement:
        """Place the element shed during a step of length h (s) at the body state given."""
        x, y = body.x, body.y
        # Tail panel: tangent, length, collocation point.
        ex, ey = x[-1] - x[-2], y[-1] - y[-2]
        ell_t = math.hypot(ex, ey)
        ex, ey = ex / ell_t, ey / ell_t
        cxt, cyt = 0.5 * (x[-1] + x[-2]), 0.5 * (y[-1] + y[-2])
        n_att = len(self.wake.attached_xi)
        if self.shedding == "point":
            # On the trailing edge's path of the step, POINT_SHED_FRACTION of the way back.
            xo, yo = self.committed_body.x[-1], self.committed_body.y[-1]
            x_new = x[-1] + POINT_SHED_FRACTION * (xo - x[-1])
            y_new = y[-1] + POINT_SHED_FRACTION * (yo - y[-1])
            element = Shed(cxt, cyt, 0.0, x_new, y_new)
            return _Placement(element, None, None, None, n_att, ex, ey, ell_t)
        # The sheet shed during the step: a uniform segment [s0, s0 + seg] (see shed_segment).
        q = (self._u_tail[0] - body.u[-1]) * ex + (self._u_tail[1] - body.v[-1]) * ey
        q = max(q, 0.0)  # never place it upstream onto the body
        seg = h * q
        s0 = shed_segment(ell_t, seg)
        # Vortices still upstream of the tail node ride with the tail, one segment further a step.
        xi_all = np.empty(n_att + 1)  # the attached ones, then the new segment's centre
        xi_all[:n_att] = self.wake.attached_xi
        xi_all[:n_att] += seg
        xi_all[n_att] = s0 + 0.5 * seg
        x_all = cxt + xi_all * ex
        y_all = cyt + xi_all * ey
        x_new = cxt + (s0 + 0.5 * seg) * ex  # the segment's centre: its impulse and far field
        y_new = cyt + (s0 + 0.5 * seg) * ey
        element = Shed(cxt + s0 * ex, cyt + s0 * ey, seg, x_new, y_new)
        return _Placement(element, xi_all, x_all, y_all, n_att, ex, ey, ell_t)

    def _wake_at_body(self, body: BodyState, place: _Placement) -> tuple[np.ndarray, ...]:
        """The wake's velocity at the N collocation points followed by the N node vortices (u, v),
        and the frozen wake's share of it at the node vortices (u, v)."""
        x, y, N, w = body.x, body.y, body.panels, self.wake
        px = np.concatenate((0.5 * (x[1:] + x[:-1]), x[:N]))
        py = np.concatenate((0.5 * (y[1:] + y[:-1]), y[:N]))
        uw, vw = np.zeros(px.shape[0]), np.zeros(px.shape[0])
        w.add_frozen_velocity(px, py, uw, vw)
        u_frozen, v_frozen = uw[N:].copy(), vw[N:].copy()
        add_induced_velocity(px, py, w.x[w.free], w.y[w.free], w.gamma[w.free], 0.0, uw, vw)
        if place.attached:
            g_att = w.gamma[w.attached]
            add_induced_velocity(px, py, place.attached_x, place.attached_y, g_att, 0.0, uw, vw)
        return uw, vw, u_frozen, v_frozen

    @staticmethod
    def _motion(dynamics: Dynamics | None, last_slip: np.ndarray) -> Motion:
        """Newton's rows for the kernel (none when towed); the slip lagged from the last iterate, or
        from the last committed solution."""
        if dynamics is None:
            return Motion(False, True, _ZERO2, _ZERO2, _ZERO2, 0.0, 0.0, last_slip, 0.0, 0.0)
        d = dynamics
        slip = d.lagged if d.lagged is not None else last_slip
        gu, gv = d.velocity_iterate
        return Motion(
            True,
            d.lateral_free,
            d.mass,
            d.velocity_history,
            d.extra_force,
            d.drag_force,
            d.drag_slope,
            slip,
            gu,
            gv,
        )

    def _suction(self, body, place, un, vn, gamma, gamma_new, moved) -> np.ndarray:
        """Leading-edge suction: the in-plane force on the node vortices, along the head tangent (N/m).

        (un, vn): the wake's velocity at the node vortices (this array is completed in place with the
        shed element's); moved: the solved reference velocity less the iterate (the node vortices
        move with the solved one).
        """
        x, y, N, e = body.x, body.y, body.panels, place.element
        if e.length > 1e-9 * place.ell:
            ku, kv = segment_velocity(x[:N], y[:N], e.xa, e.ya, place.ex, place.ey, e.length)
        else:
            ku, kv = influence(x[:N], y[:N], np.array([e.x]), np.array([e.y]), 0.0)
            ku, kv = ku[:, 0], kv[:, 0]
        un += gamma_new * ku
        vn += gamma_new * kv
        f_t = self.rho * bound_vortex_force(
            x, y, body.u[:N] + moved[0], body.v[:N] + moved[1], gamma[:N], un, vn
        )
        tx0, ty0 = x[1] - x[0], y[1] - y[0]
        norm0 = math.hypot(tx0, ty0)
        return np.array([f_t * tx0 / norm0, f_t * ty0 / norm0])

    def _impulse_force(
        self, body, place, gamma, gamma_new, weights, imp_stack
    ) -> tuple[np.ndarray, np.ndarray]:
        """The vortex impulse rho sum Gamma (y, -x) over body and wake (kg/s per span) and the force
        it gives, F = -d/dt impulse by the backward difference (N/m)."""
        e = place.element
        imp = self.rho * (
            np.array([gamma @ body.y + gamma_new * e.y, -(gamma @ body.x + gamma_new * e.x)])
            + self.wake.impulse(place.attached_x, place.attached_y)
        )
        return imp, -(weights[-1] * imp + weights[:-1] @ imp_stack)

    def commit(self, body: BodyState, sol: FlowSolution) -> None:
        """Accept a solution: add its shed vortex to the wake, freeze the far wake, keep history."""
        w = self.wake
        w.append(sol.gamma_new)
        if sol.attached_xi is None:  # point shedding: the new vortex is free at once
            w.x[w.n - 1], w.y[w.n - 1] = sol.x_new, sol.y_new
        else:
            att = slice(w.n - sol.attached_xi.shape[0], w.n)
            w.x[att], w.y[att] = sol.attached_x, sol.attached_y
            # Those now past the tail node are released into the free wake (history starts afresh).
            keep = sol.attached_xi < sol.tail_xi
            w.attached_xi = sol.attached_xi[keep].tolist()
        self._last_dt2 = self._last_dt
        self._last_dt = sol.t - self.history[-1].t
        self.history = self.history[-BACKWARD_ORDER + 1 :] + [sol] if BACKWARD_ORDER > 1 else [sol]
        self.body = body
        self.t = sol.t
        w.freeze_beyond(body.x[-1] - self.wake_cutoff, body.x[-1], body.y[-1], self.delta2)
        self._u_tail = self._fluid_velocity_at_tail(body, sol.gamma)

    _last_dt: float | None = None
    _last_dt2: float | None = None

    @property
    def committed_body(self) -> BodyState:
        """The body state of the last committed solution (RuntimeError before :meth:`start`)."""
        if self.body is None:
            raise RuntimeError("the flow has not started: no committed body state")
        return self.body

    def deformation_power(self, sol: FlowSolution, velocity: np.ndarray) -> float:
        """Power the body spends on its deformation, W/m: P = - sum_i load_i n_i . (v_i - (U, V)).

        load_i is panel i's pressure jump times its length along its normal n_i (the force on the
        body), v_i the panel's velocity at the committed body state. Zero before the first solve
        with a history (the initial state).
        """
        load = np.asarray(sol.panel_load, dtype=float)
        if not load.any():
            return 0.0
        _ell, _tx, _ty, nx, ny, _cx, _cy, cu, cv = self._panels(self.committed_body)
        return float(-(load * (nx * (cu - velocity[0]) + ny * (cv - velocity[1]))).sum())

    def pressure_moment(self, sol: FlowSolution, point: np.ndarray) -> float:
        """Moment of the panel loads about ``point`` (x, y), N m/m, counter-clockwise positive (nose-up
        for the head at +x): M = sum_i load_i (m_i - point) x n_i, each panel's load (its pressure jump
        times its length along its normal n_i) at its midpoint m_i, as the power takes it. Zero
        before the first solve with a history."""
        load = np.asarray(sol.panel_load, dtype=float)
        if not load.any():
            return 0.0
        _ell, tx, ty, _nx, _ny, cx, cy, _cu, _cv = self._panels(self.committed_body)
        return float((load * ((cx - point[0]) * tx + (cy - point[1]) * ty)).sum())  # a x n = a . t, n = z x t

    def total_circulation(self) -> float:
        """Bound plus all wake circulation at the last committed time (zero by Kelvin)."""
        return self.history[-1].bound_circulation + self.wake.total_circulation()
