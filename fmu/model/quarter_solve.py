"""One flow solve of the quarter lattice (the scheme: quarter.py's docstring), in named steps: the
lattice's points (:func:`_lattice`), the wake's velocity there (:func:`_onset`), the forces as rows
linear in the bound circulations (:func:`_force_rows`), the linear system (:func:`_linear_system`: no
penetration at the collocation points and, for a free swimmer, Newton's law), then the solution's
forces (:func:`_solution`).

Unknowns: the bound vortices Gamma_0 .. Gamma_(N-1) and, for a free swimmer, the reference velocity
(U, V). Kelvin holds by construction: the wake's lattice view is linear in the bound circulation
G_now = sum Gamma (quarter.QuarterFlow.wake_view), and the sheet shed during the step holds
G_before - G_now.

The forces. With R a quarter turn (R(a, b) = (-b, a)), t and n = z x t the unit tangent (head to
tail) and normal, P_k the vortices and P_TE the trailing edge:

- total, from the vortex impulse expressed through the body: F = -d/dt rho sum_k Gamma_k (y_k, -x_k)
  + rho dG/dt (y_TE, -x_TE) + rho sum_k Gamma_k (v_k, -u_k) - rho (h / 4) d/dt [G (t_y, -t_x)]_TE:
  the bound vortices' impulse; the sheet shed at the edge; the wake's drift, by action and reaction
  minus the wake's force on the bound vortices ((u_k, v_k) the wake's velocity there); the lattice
  view lumping each wake element a quarter element nearer the edge than its sheet's middle. (The
  impulse of the wake as it is, differenced in time, is accurate only laterally, and only for a
  while: its axial part is a small difference of the wake's lateral positions, and a free sheet of
  point vortices gets ragged.)
- suction, rho (sum_k Gamma_k w_k) t_head, w_k the normal relative velocity at vortex k: the bound
  vortices' part exactly, the rest interpolated from the collocation points, where no penetration
  makes it minus the bound part;
- pressure, normal to the spine (the paper's force): rho sum_k [-dGamma_k/dt R(P_TE - P_k) - V_k
  Gamma_k n_k] (the potential jump's rate integrated exactly against the normal; the
  Kutta-Joukowski term with V_k the relative tangential velocity at vortex k), plus a junction load
  along the trailing edge's normal that makes its lateral component the total's less the suction's.

Measured (towed wave swimmer, A* = 0.001 to 0.005, sigma = 5 to 15; heaving plate against Garrick
and Theodorsen): all three converge at second order; without the junction load the pressure force
converges at first order.

Within a coupling iteration (free swimmer) the terms quadratic in the circulations are lagged: the
suction, the tangential velocities V_k and the youngest wake elements' share of the wake's velocity
at the vortices (``Dynamics.lagged``: this solution's ``lagged``); a towed solve computes the forces
from its own solution.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .panel import BACKWARD_ORDER, BodyState, Dynamics, FlowSolution
from .quarter_kernels import Coupling, Iterate, StepArrays, iterate
from .vortex import add_capped_velocity, influence
from .wake import Wake

# The wake's lattice view acts on the lattice's points with the exact kernel outside a radius of
# CORE_FRACTION elements of each of its vortices and a solid-body core inside (vortex.add_capped_velocity).
# A wake leaving the edge keeps its vortices at least half an element from every lattice point (the
# first is a quarter element past the edge, the last collocation point a quarter element before it),
# so the core changes nothing there (measured: 5e-12 in St on a default run, from its first step);
# it bounds the velocity of a wake that comes back onto the body, as a tethered swimmer's does (with
# the exact kernel, at 10 elements and T/16, a wake vortex met a collocation point after 16 periods
# and the circulations blew up).
CORE_FRACTION = 0.25


class QuarterFlow(Protocol):
    """What a solve reads of quarter.QuarterFlow (declared here: quarter.py imports this module)."""

    rho: float
    h: float
    wake: Wake
    history: list[FlowSolution]
    step_cache: _Step | None

    @property
    def committed_bound_circulation(self) -> float: ...

    def wake_view(self, body: BodyState, dt: float) -> View: ...

    def backward(self, past: list[FlowSolution], t: float) -> np.ndarray: ...


@dataclass
class View:
    """The lattice view of the active wake for one solve: per element its strength as ``const + coef
    * G_now`` (G_now the bound circulation being solved for) and its quarter point; the shed sheet's
    length lam at this solve and the sheet shed during the step (q dt, m)."""

    w_const: np.ndarray
    w_coef: np.ndarray
    x: np.ndarray
    y: np.ndarray
    lam: float
    shed_length: float


@dataclass
class _Lattice:
    """The lattice at this instant: vortices (xv, yv; normals nvx, nvy), collocation points (cx, cy;
    normals cnx, cny), the shape's velocity at both (the velocity iterate taken out), and the
    trailing edge (position, normal)."""

    xv: np.ndarray
    yv: np.ndarray
    nvx: np.ndarray
    nvy: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    cnx: np.ndarray
    cny: np.ndarray
    su: np.ndarray  # at the collocation points
    sv: np.ndarray
    vu: np.ndarray  # at the vortices
    vv: np.ndarray
    tail: np.ndarray  # (x, y) of the trailing edge
    tail_normal: np.ndarray
    head_tangent: np.ndarray


@dataclass
class _Onset:
    """Velocity at the collocation points and the vortices (2N rows: collocation first) of the wake,
    as const + coef * G_now."""

    u_const: np.ndarray
    v_const: np.ndarray
    u_coef: np.ndarray
    v_coef: np.ndarray


@dataclass
class _Lagged:
    """What a coupling iteration takes from the previous one: the suction (N/m), G (m^2/s) and the
    relative tangential velocities at the vortices (m/s)."""

    suction: np.ndarray
    G: float
    tangential: np.ndarray

    def pack(self) -> np.ndarray:
        return np.concatenate((self.suction, [self.G], self.tangential))

    @classmethod
    def unpack(cls, v: np.ndarray) -> _Lagged:
        return cls(v[:2], float(v[2]), v[3:])


def _lattice(body: BodyState, gu: float, gv: float) -> _Lattice:
    assert body.tx is not None and body.ty is not None, "the quarter lattice needs the tangents"
    nx, ny = -body.ty, body.tx
    v, c = slice(1, -1, 2), slice(2, -1, 2)
    return _Lattice(
        body.x[v], body.y[v], nx[v], ny[v], body.x[c], body.y[c], nx[c], ny[c],
        body.u[c] - gu, body.v[c] - gv, body.u[v] - gu, body.v[v] - gv,
        np.array([body.x[-1], body.y[-1]]), np.array([nx[-1], ny[-1]]), np.array([body.tx[0], body.ty[0]]),
    )  # fmt: skip


def _onset(flow: QuarterFlow, lat: _Lattice, view: View) -> _Onset:
    """The frozen wake and the active wake's lattice view (exact kernel) at the lattice's points."""
    px, py = np.concatenate((lat.cx, lat.xv)), np.concatenate((lat.cy, lat.yv))
    N, w = lat.xv.shape[0], flow.wake
    u, v = np.zeros(2 * N), np.zeros(2 * N)
    w.add_frozen_velocity(px, py, u, v)
    r2 = (CORE_FRACTION * flow.h) ** 2
    add_capped_velocity(px, py, view.x, view.y, view.w_const, r2, u, v)
    uk, vk = np.zeros(2 * N), np.zeros(2 * N)
    young = view.w_coef != 0.0  # only the youngest elements depend on G_now
    add_capped_velocity(px, py, view.x[young], view.y[young], view.w_coef[young], r2, uk, vk)
    return _Onset(u, v, uk, vk)


@dataclass
class _Step:
    """What a step's coupling iterations share: the backward-difference weights and their history
    sums, the lattice's points, the wake's lattice view and its velocity at the lattice, and the
    bound vortices' influence at the collocation points and at each other."""

    t: float
    key: bytes
    lat: _Lattice
    view: View
    arrays: StepArrays


HISTORY_FIELDS = ("body_impulse", "bound_total", "tail_term", "gamma", "mu")


def prepare(flow: QuarterFlow, body: BodyState, t: float, velocity: np.ndarray) -> _Step:
    """The step's shared part at time t for the body's positions (``velocity``: the reference
    velocity the body's node velocities hold, which sets the sheet's speed off the edge)."""
    past = flow.history[-BACKWARD_ORDER:]
    w = flow.backward(past, t)
    lat = _lattice(body, float(velocity[0]), float(velocity[1]))
    view = flow.wake_view(body, t - past[-1].t)
    kuv, kvv = influence(lat.xv, lat.yv, lat.xv, lat.yv, 1e-300)
    np.fill_diagonal(kuv, 0.0)
    np.fill_diagonal(kvv, 0.0)
    ku, kv = influence(lat.cx, lat.cy, lat.xv, lat.yv, 0.0)
    hist = {name: w[:-1] @ np.array([getattr(p, name) for p in past]) for name in HISTORY_FIELDS}
    o = _onset(flow, lat, view)
    arrays = StepArrays(
        lat.xv, lat.yv, lat.nvx, lat.nvy, lat.cnx, lat.cny, lat.su, lat.sv, lat.vu, lat.vv,
        lat.tail, lat.tail_normal, lat.head_tangent, o.u_const, o.v_const, o.u_coef, o.v_coef,
        ku, kv, kuv, kvv, hist["body_impulse"], float(hist["bound_total"]), hist["tail_term"],
        hist["gamma"], hist["mu"], float(w[-1]), flow.rho, flow.h,
    )  # fmt: skip
    return _Step(t, _key(body, t), lat, view, arrays)


def _key(body: BodyState, t: float) -> bytes:
    return np.float64(t).tobytes() + body.x.tobytes() + body.y.tobytes()


def solve(flow: QuarterFlow, body: BodyState, t: float, dynamics: Dynamics | None) -> FlowSolution:
    """The flow at time t for the body state given (module docstring); changes no state. The step's
    shared part (:func:`prepare`) is kept while the body's positions and t stay the same (the
    coupling's iterations change only its velocity)."""
    gu, gv = dynamics.velocity_iterate if dynamics is not None else (0.0, 0.0)
    step = flow.step_cache
    if step is None or step.key != _key(body, t):
        ref = np.zeros(2)
        if dynamics is not None:
            ref = (
                dynamics.velocity_iterate
                if dynamics.velocity_predicted is None
                else dynamics.velocity_predicted
            )
        body_ref = BodyState(body.x, body.y, body.u - gu + ref[0], body.v - gv + ref[1], body.tx, body.ty)
        step = flow.step_cache = prepare(flow, body_ref, t, ref)
    N = step.lat.xv.shape[0]
    last = flow.history[-1]
    if dynamics is not None and dynamics.lagged is not None:
        lag = _Lagged.unpack(dynamics.lagged)
    else:
        lag = _Lagged(last.suction, flow.committed_bound_circulation, last.lagged_tangential(N))
    return _solution(flow, body, step, iterate(step.arrays, _coupling(dynamics, lag)), dynamics is not None)


def _coupling(d: Dynamics | None, lag: _Lagged) -> Coupling:
    z2 = np.zeros(2)
    if d is None:
        return Coupling(False, True, z2, z2, z2, 0.0, 0.0, 0.0, lag.suction, lag.G, lag.tangential)
    return Coupling(
        True, d.lateral_free, d.mass, d.velocity_history, d.extra_force, d.drag_force, d.drag_slope,
        float(d.velocity_iterate[0]), lag.suction, lag.G, lag.tangential,
    )  # fmt: skip


def _solution(flow: QuarterFlow, body: BodyState, step: _Step, it: Iterate, free: bool) -> FlowSolution:
    """The FlowSolution of one iteration: its circulations and forces, the sheet shed during the step
    (a free vortex at its middle, on the edge's tangent), and what the next iteration lags."""
    lat, view, G = step.lat, step.view, float(it.G)
    assert body.tx is not None and body.ty is not None
    shed = 0.5 * view.shed_length
    body_impulse = flow.rho * np.array([it.gamma @ lat.yv, -(it.gamma @ lat.xv)])
    return FlowSolution(
        t=step.t,
        gamma=it.gamma,
        gamma_new=flow.committed_bound_circulation - G,
        x_new=float(body.x[-1] + shed * body.tx[-1]),
        y_new=float(body.y[-1] + shed * body.ty[-1]),
        mu=it.mu_mean,
        force_pressure=it.force_pressure,
        force_impulse=it.force_impulse,
        suction=it.suction,
        impulse=body_impulse,  # the bound vortices' (the wake's enters the force through the body)
        panel_load=it.load,
        slip=None,
        lagged=_Lagged(it.suction, G, it.tangential).pack(),
        velocity=it.velocity if free else None,
        lam=view.lam,
        body_impulse=body_impulse,
        bound_total=G,
        tail_term=-G * lat.tail_normal,
    )
