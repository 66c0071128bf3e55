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
from typing import TYPE_CHECKING

import numpy as np

from .panel import BACKWARD_ORDER, BodyState, Dynamics, FlowSolution
from .vortex import add_induced_velocity, influence

if TYPE_CHECKING:
    from .quarter import QuarterFlow, _View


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


def _onset(flow: QuarterFlow, lat: _Lattice, view: _View) -> _Onset:
    """The frozen wake and the active wake's lattice view (exact kernel) at the lattice's points."""
    px, py = np.concatenate((lat.cx, lat.xv)), np.concatenate((lat.cy, lat.yv))
    N, w = lat.xv.shape[0], flow.wake
    u, v = np.zeros(2 * N), np.zeros(2 * N)
    w.add_frozen_velocity(px, py, u, v)
    add_induced_velocity(px, py, view.x, view.y, view.w_const, 0.0, u, v)
    uk, vk = np.zeros(2 * N), np.zeros(2 * N)
    young = view.w_coef != 0.0  # only the youngest elements depend on G_now
    add_induced_velocity(px, py, view.x[young], view.y[young], view.w_coef[young], 0.0, uk, vk)
    return _Onset(u, v, uk, vk)


def _force_rows(flow, lat, view, onset, past, w, lag: _Lagged) -> tuple[np.ndarray, ...]:  # noqa: PLR0913
    """The total force (impulse) and the pressure force as rows linear in Gamma, ``a @ Gamma + b``
    each (module docstring), the lagged terms taken from ``lag``: (total a, b, pressure a, b)."""
    rho, N, h = flow.rho, lat.xv.shape[0], flow.h
    N2 = slice(N, 2 * N)
    tail = np.array([lat.tail[1], -lat.tail[0]])
    hist = lambda name: w[:-1] @ np.array([getattr(p, name) for p in past])  # noqa: E731
    uw = onset.u_const[N2] + onset.u_coef[N2] * lag.G
    vw = onset.v_const[N2] + onset.v_coef[N2] * lag.G
    fa = -w[-1] * rho * np.array([lat.yv, -lat.xv]) + rho * np.array([vw, -uw])
    turn = -lat.tail_normal  # (t_y, -t_x) at the edge
    fa += (rho * w[-1] * (tail - 0.25 * h * turn))[:, None]
    fb = -hist("body_impulse") + rho * hist("bound_total") * tail - rho * 0.25 * h * hist("tail_term")
    # Pressure: -rho dGamma_k/dt R(P_TE - P_k) - rho V_k Gamma_k n_k, then the junction load.
    arm = np.array([-(lat.tail[1] - lat.yv), lat.tail[0] - lat.xv])
    pa = -rho * w[-1] * arm - rho * lag.tangential * np.array([lat.nvx, lat.nvy])
    pb = -rho * arm @ hist("gamma")
    n = lat.tail_normal
    pa = pa + np.outer(n, fa[1] - pa[1]) / n[1]
    pb = pb + n * (fb[1] - lag.suction[1] - pb[1]) / n[1]
    return fa, fb, pa, pb


def solve(flow: QuarterFlow, body: BodyState, t: float, dynamics: Dynamics | None) -> FlowSolution:
    """The flow at time t for the body state given (module docstring); changes no state."""
    past = flow.history[-BACKWARD_ORDER:]
    w = flow.backward(past, t)
    gu, gv = dynamics.velocity_iterate if dynamics is not None else (0.0, 0.0)
    lat = _lattice(body, gu, gv)
    view = flow.wake_view(body, t - past[-1].t)
    onset = _onset(flow, lat, view)
    N = lat.xv.shape[0]
    ku, kv = influence(lat.cx, lat.cy, lat.xv, lat.yv, 0.0)
    last = flow.history[-1]
    if dynamics is not None and dynamics.lagged is not None:
        lag = _Lagged.unpack(dynamics.lagged)
    else:
        lag = _Lagged(last.suction, flow.committed_bound_circulation, last.lagged_tangential(N))
    z = _linear_system(
        lat, onset, (ku, kv), _force_rows(flow, lat, view, onset, past, w, lag), w[-1], dynamics, lag
    )
    gamma = z[:N]
    velocity = z[N : N + 2] if dynamics is not None else np.zeros(2)
    return _solution(flow, body, lat, view, onset, (ku, kv), gamma, velocity, past, w, t, dynamics)


def _linear_system(lat, onset, kb, rows, w_now, dynamics, lag) -> np.ndarray:  # noqa: PLR0913
    """Solve no penetration at the collocation points (and Newton's law along x and y when free)."""
    N = lat.xv.shape[0]
    cn = slice(0, N)
    ku, kv = kb
    m = N + 2 if dynamics is not None else N
    A = np.zeros((m, m))
    rhs = np.zeros(m)
    A[:N, :N] = ku * lat.cnx[:, None] + kv * lat.cny[:, None]
    A[:N, :N] += (onset.u_coef[cn] * lat.cnx + onset.v_coef[cn] * lat.cny)[:, None]  # the wake's G_now share
    rhs[:N] = (lat.su - onset.u_const[cn]) * lat.cnx + (lat.sv - onset.v_const[cn]) * lat.cny
    if dynamics is None:
        return np.linalg.solve(A, rhs)
    d = dynamics
    _, _, pa, pb = rows
    A[:N, N], A[:N, N + 1] = -lat.cnx, -lat.cny
    # M (w_now U + hist) = F_pressure(Gamma) + extra + drag(U); extra: the lagged suction, when chosen.
    for k in range(2):
        A[N + k, :N] = -pa[k]
        A[N + k, N + k] = d.mass[k] * w_now
        rhs[N + k] = -d.mass[k] * d.velocity_history[k] + d.extra_force[k] + pb[k]
    A[N, N] -= d.drag_slope
    rhs[N] += d.drag_force - d.drag_slope * d.velocity_iterate[0]
    if not d.lateral_free:
        A[N + 1] = 0.0
        A[N + 1, N + 1] = 1.0
        rhs[N + 1] = 0.0
    return np.linalg.solve(A, rhs)


def _solution(flow, body, lat, view, onset, kb, gamma, velocity, past, w, t, dynamics) -> FlowSolution:  # noqa: PLR0913
    """Circulations, the forces (total, suction, pressure), the element loads and what to lag."""
    N = gamma.shape[0]
    G = float(gamma.sum())
    N2 = slice(N, 2 * N)
    # Velocity at the vortices: the bound vortices' (exact kernel, no self term) and the wake's.
    kuv, kvv = influence(lat.xv, lat.yv, lat.xv, lat.yv, 1e-300)
    np.fill_diagonal(kuv, 0.0)
    np.fill_diagonal(kvv, 0.0)
    ub, vb = kuv @ gamma, kvv @ gamma
    ku, kv = kb
    rest = flow.interpolate_to_vortices(-((ku @ gamma) * lat.cnx + (kv @ gamma) * lat.cny))
    suction = flow.rho * float(gamma @ (ub * lat.nvx + vb * lat.nvy + rest)) * lat.head_tangent
    vel_u = ub + onset.u_const[N2] + onset.u_coef[N2] * G - lat.vu - velocity[0]
    vel_v = vb + onset.v_const[N2] + onset.v_coef[N2] * G - lat.vv - velocity[1]
    tangential = vel_u * lat.nvy - vel_v * lat.nvx  # . t, t = (n_y, -n_x)
    fa, fb, pa, pb = _force_rows(flow, lat, view, onset, past, w, _Lagged(suction, G, tangential))
    # Element loads (the deformation power only): rho (h D(mean mu)/Dt - V Gamma) along the normal.
    mu = -np.cumsum(gamma)
    mu_mean = 0.25 * np.append(0.0, mu[:-1]) + 0.75 * mu
    dmu = w[-1] * mu_mean + w[:-1] @ np.array([p.mu for p in past])
    load = flow.rho * (flow.h * dmu - gamma * tangential)
    shed = 0.5 * view.shed_length  # the step's sheet becomes a free vortex at its middle
    return FlowSolution(
        t=t,
        gamma=gamma,
        gamma_new=flow.committed_bound_circulation - G,
        x_new=float(body.x[-1] + shed * body.tx[-1]),
        y_new=float(body.y[-1] + shed * body.ty[-1]),
        mu=mu_mean,
        force_pressure=pa @ gamma + pb,
        force_impulse=fa @ gamma + fb,
        suction=suction,
        impulse=flow.rho
        * np.array([gamma @ lat.yv + view.w_const @ view.y, -(gamma @ lat.xv + view.w_const @ view.x)]),
        panel_load=load,
        slip=None,
        lagged=_Lagged(suction, G, tangential).pack(),
        velocity=velocity if dynamics is not None else None,
        near_x=view.x,
        near_y=view.y,
        near_gamma=view.w_const + view.w_coef * G,
        lam=view.lam,
        body_impulse=flow.rho * np.array([gamma @ lat.yv, -(gamma @ lat.xv)]),
        bound_total=G,
        tail_term=-G * lat.tail_normal,
    )
