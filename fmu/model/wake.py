"""The wake: point vortices shed from the tail, free near the body and frozen far behind it.

Circulations are counter-clockwise positive (m^2/s), positions in metres, in the inertial frame.
Storage is oldest first: [0, first_active) are frozen, [first_active, n - attached) are free (they
move with the flow), and the last ``len(attached_xi)`` ones are still upstream of the tail node
and ride with the tail (segment shedding only; see panel.py).

Far wake. A vortex more than ``wake_cutoff`` behind the tail stops moving and stops acting on the
free wake. It keeps its circulation in Kelvin's sum and its (now constant) impulse, and still acts
on the body: directly at first, then through the multipole summary of its block of CLUSTER_SIZE
(dropping its influence would switch a velocity off within one step, and the backward difference
of the doublets turns each such switch into a force spike).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .jit import kernel
from .vortex import MULTIPOLE_TERMS, add_induced_velocity, add_multipole_velocity, multipole_coefficients

CLUSTER_SIZE = 64


@dataclass
class Wake:
    """Point vortices shed from the tail, oldest first (see the module docstring)."""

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
    # The newest vortices, still upstream of the tail node, ride with the tail (segment shedding):
    # their distances past the last collocation point, m.
    attached_xi: list[float] = field(default_factory=list)

    @classmethod
    def empty(cls, capacity: int = 1024) -> Wake:
        z = np.zeros
        return cls(
            z(capacity),
            z(capacity),
            z(capacity),
            z(capacity),
            z(capacity),
            z(capacity),
            z(capacity),
            age=z(capacity, dtype=np.int64),
        )

    def grow(self) -> None:
        cap = 2 * self.x.shape[0]
        for name in ("x", "y", "gamma", "u_prev", "v_prev", "u_prev2", "v_prev2", "age"):
            old = getattr(self, name)
            new = np.zeros(cap, dtype=old.dtype)
            new[: self.n] = old[: self.n]
            setattr(self, name, new)

    def append(self, gamma: float) -> None:
        """Add a vortex of circulation ``gamma`` (m^2/s) at the end; its position is set by the caller."""
        if self.n == self.x.shape[0]:
            self.grow()
        self.gamma[self.n] = gamma
        self.age[self.n] = 0
        self.n += 1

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
        """sum Gamma (y, -x) over all wake vortices (m^3/s, without rho); the attached ones at
        (x_att, y_att) when given."""
        f = self.free if x_att is not None else self.active
        g = self.gamma[f]
        out = self.frozen_impulse + np.array([g @ self.y[f], -(g @ self.x[f])])
        if x_att is not None:
            ga = self.gamma[self.attached]
            out = out + np.array([ga @ y_att, -(ga @ x_att)])
        return out

    def freeze_beyond(self, limit_x: float, tail_x: float, tail_y: float, delta2: float) -> None:
        """Freeze the free vortices (oldest first) whose x is below ``limit_x`` (m), then summarise
        full blocks of frozen vortices by multipoles (see :meth:`cluster_frozen`).

        A frozen vortex no longer acts on the free wake, nor the free wake on it: the pair's
        velocities stop together, so the wake's impulse keeps changing only through the body. The
        Adams-Bashforth histories of the free vortices still hold the newly frozen ones' velocity,
        though; left there, it moves them for two more steps without the reaction (measured: the
        impulse force of a heaving plate shifted by -1.9 % of its mean at T/40). It is taken out,
        evaluated at the current positions (``delta2``: the wake's squared core radius, m^2).
        """
        i0 = i = self.first_active
        stop = self.n - len(self.attached_xi)
        while i < stop and self.x[i] < limit_x:
            self.frozen_circulation += self.gamma[i]
            self.frozen_impulse += (self.gamma[i] * self.y[i], -self.gamma[i] * self.x[i])
            i += 1
        self.first_active = i
        if i > i0 and stop > i:
            f, j = slice(i, stop), slice(i0, i)
            du = np.zeros(stop - i)
            dv = np.zeros(stop - i)
            add_induced_velocity(self.x[f], self.y[f], self.x[j], self.y[j], self.gamma[j], delta2, du, dv)
            for name, d in (("u_prev", du), ("u_prev2", du), ("v_prev", dv), ("v_prev2", dv)):
                getattr(self, name)[f] -= d
        self.cluster_frozen(tail_x, tail_y)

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

    def convect(self, u: np.ndarray, v: np.ndarray, steps: Steps) -> None:
        """Move the free vortices with their velocities (u, v) now (m/s) by Adams-Bashforth over the
        step ``steps`` (:func:`adams_bashforth`), in place."""
        lo, hi = self.free.start, self.free.stop
        vortices = Convected(
            self.x[lo:hi], self.y[lo:hi], u, v,
            self.u_prev[lo:hi], self.v_prev[lo:hi], self.u_prev2[lo:hi], self.v_prev2[lo:hi], self.age[lo:hi],
        )  # fmt: skip
        adams_bashforth(vortices, steps)

    def add_frozen_velocity(self, px: np.ndarray, py: np.ndarray, u: np.ndarray, v: np.ndarray) -> None:
        """Add the velocity (m/s) of the frozen far wake at points p to (u, v) (exact kernel; they
        are far away)."""
        if self.first_active > self.n_clustered:
            b = slice(self.n_clustered, self.first_active)
            add_induced_velocity(px, py, self.x[b], self.y[b], self.gamma[b], 0.0, u, v)
        if self.cluster_x.shape[0]:
            add_multipole_velocity(px, py, self.cluster_x, self.cluster_y, self.cluster_coef, u, v)


class Convected(NamedTuple):
    """Vortices being convected: positions x, y (m), their velocities now u, v and at the two
    previous steps (u1, v1), (u2, v2) (m/s), and how many steps each has taken (age)."""

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    u1: np.ndarray
    v1: np.ndarray
    u2: np.ndarray
    v2: np.ndarray
    age: np.ndarray


class Steps(NamedTuple):
    """The step to take (dt) and the two before it (h1, h2; 0: none), s, and the highest order."""

    dt: float
    h1: float
    h2: float
    max_order: int


@kernel
def adams_bashforth(vortices, steps):  # pragma: no cover - jitted
    """Advance positions by dt with Adams-Bashforth, in place; shift the velocity history.

    Per vortex, the order is 1 + (number of past velocities it has), capped at max_order; the
    third-order formula needs three equal steps (h1 = h2 = dt), AB2 takes the step ratio dt / h1.
    h1 = 0 means no previous step at all.
    """
    x, y, u, v, u1, v1, u2, v2, age = vortices
    dt, h1, h2, max_order = steps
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
