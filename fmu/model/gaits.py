"""Body kinematics: where the spine nodes are, and how fast they move, relative to the reference point.

Frame: x is the swimming direction (the head leads, at larger x), y is lateral, yaw is fixed.
Arc length s runs from the head (s = 0) to the tail (s = L); node j sits at s_j = j L / N.

What the simulation needs from a gait is the small :class:`Gait` protocol: ``shape(theta, omega)``
(node positions x, y and velocities u, v relative to the reference point, m and m/s; ``theta`` is
the beat phase in radians, integrated from the frequency by the caller so a frequency change keeps
the shape continuous, and ``omega = d theta / dt``), its ``amplitude`` input and
``with_amplitude``, whether the body may recoil laterally when it swims freely
(``lateral_recoil``), and its peak-to-peak tail excursion (``tail_excursion``, the A of
St = f A / U), and the point the hydrodynamic moment is taken about (``moment_point``: a wave's
reference point, a plate's pivot). :func:`gait_from_spec` builds the gait a spec names. This module
loads no numba kernel until a wave's shape is asked for, so linear theory can use it without the
panel solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Protocol

import numpy as np

from .schema import Spec

# Gauss-Legendre nodes on [0, 1]: the spine integrals are smooth, 8 points per panel reach round-off.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


TAIL_PHASES = 721  # phases of one period (every half degree) over which a tail excursion is measured


class GaitError(ValueError):
    """A gait that cannot be realised by an inextensible spine (|dy/ds| >= 1 somewhere)."""


class Gait(Protocol):
    """What the simulation needs from any gait (module docstring)."""

    @property
    def amplitude(self) -> float:
        """The amplitude input (m): a wave's tail-beat amplitude A, a plate's heave h0."""
        ...

    @property
    def lateral_recoil(self) -> bool:
        """Whether a free swimmer with this gait recoils laterally (False: its lateral motion is
        prescribed, as a plate's heave is)."""
        ...

    def with_amplitude(self, amplitude: float) -> Gait:
        """The same gait with another amplitude input (m)."""
        ...

    def shape(self, theta: float, omega: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions x, y (m) and velocities u, v (m/s) of the stations, relative to the reference point."""
        ...

    def tangents(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        """The spine's unit tangent (head to tail) at the stations."""
        ...

    def tail_excursion(self) -> float:
        """Peak-to-peak lateral excursion of the tail over a period (m)."""
        ...

    def moment_point(self, theta: float) -> tuple[float, float]:
        """Where the hydrodynamic moment is taken at phase theta, relative to the reference point (m):
        a wave's reference point itself, a plate's pivot."""
        ...


def gait_from_spec(
    spec: Spec, amplitude: float | None = None, stations: tuple[float, ...] | None = None
) -> TravellingWave | RigidPlate:
    """The gait a spec names, on ``numerics.panels`` panels (``amplitude``: another amplitude input;
    ``stations``: the arc lengths, as fractions of L, where its shape is given; None: the N + 1 nodes
    s_j = j L / N)."""
    g, L, N = spec.gait, spec.body.length, spec.numerics.panels
    if g.type == "wave":
        lam = g.wavelength if g.wavelength is not None else L
        a = g.amplitude if amplitude is None else amplitude
        return TravellingWave(L, a, lam, g.epsilon, N, spec.body.com, stations)
    h = g.heave if amplitude is None else amplitude
    return RigidPlate(L, h, math.radians(g.pitch), math.radians(g.phase), g.pivot, N, stations=stations)


def _fractions(panels: int, stations: tuple[float, ...] | None) -> np.ndarray:
    """Arc lengths of the stations as fractions of L: the given ones, or the N + 1 nodes."""
    return np.linspace(0.0, 1.0, panels + 1) if stations is None else np.asarray(stations, dtype=float)


@dataclass(frozen=True)
class TravellingWave:
    """y(s,t) = 0.5 A (s/L + eps)/(1 + eps) sin(2 pi s / lambda - theta), inextensible spine.

    The axial coordinate follows dx/ds = -sqrt(1 - (dy/ds)^2), so the spine's arc length is L at
    every phase (integrated with 8-point Gauss-Legendre per panel, exact to round-off).
    ``com`` picks the reference point: ``"centroid"`` (the default: the arc-length mean of the spine,
    the centre of mass of a uniform body, so Newton's law on it is exact) or ``"midpoint"`` (the spine
    point s = L/2; Newton's law on it drops the momentum of the deformation relative to that point: a
    labelled comparison, not the model).
    """

    length: float
    amplitude: float
    wavelength: float
    epsilon: float
    panels: int
    com: str = "centroid"
    stations: tuple[float, ...] | None = None  # arc lengths / L of the shape's points; None: the nodes

    def __post_init__(self) -> None:
        slope = self.max_slope()
        if slope >= 1.0:
            raise GaitError(
                f"amplitude {self.amplitude} m with wavelength {self.wavelength} m needs a spine slope "
                f"|dy/ds| = {slope:.3f}; an inextensible spine allows < 1"
            )
        if self.com not in ("midpoint", "centroid"):
            raise GaitError(f"com must be 'midpoint' or 'centroid', got {self.com!r}")

    lateral_recoil = True  # a free wave swimmer's reference point moves laterally by Newton's law

    def with_amplitude(self, amplitude: float) -> TravellingWave:
        return self if amplitude == self.amplitude else replace(self, amplitude=amplitude)

    def tail_excursion(self) -> float:
        """The wave's prescribed peak-to-peak tail amplitude A (m)."""
        return self.amplitude

    def moment_point(self, theta: float) -> tuple[float, float]:
        """The reference point itself (the centre of mass, or the spine's midpoint with com = midpoint)."""
        return 0.0, 0.0

    def max_slope(self) -> float:
        """Largest |dy/ds| over body and phase: it is reached at the tail."""
        B = 0.5 * self.amplitude / (1.0 + self.epsilon)
        k = 2.0 * math.pi / self.wavelength
        return B * math.hypot(1.0 / self.length, (1.0 + self.epsilon) * k)

    @cached_property
    def _grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
        """Quadrature of the spine integrals: Gauss points per node interval (L/2 made a break
        point), their weights, and the index of each node and of s = L/2 in the break points."""
        L, N = self.length, self.panels
        nodes = np.linspace(0.0, L, N + 1) if self.stations is None else np.asarray(self.stations) * L
        breaks = np.union1d(nodes, [0.5 * L])
        h = np.diff(breaks)[:, None]
        sq = breaks[:-1, None] + h * _GL_X[None, :]
        w = h * _GL_W[None, :]
        return sq, w, np.searchsorted(breaks, nodes), int(np.searchsorted(breaks, 0.5 * L)), nodes

    def shape(self, theta: float, omega: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        from .spine import Quadrature, Wave, wave_shape  # numba, loaded with the first shape

        sq, w, i_nodes, i_mid, s = self._grid
        wave = Wave(self.amplitude, self.wavelength, self.epsilon, self.length, self.com == "centroid")
        return wave_shape(Quadrature(sq, w, s, i_nodes, i_mid), wave, theta, omega)

    def tangents(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        """(-sqrt(1 - y'^2), y') at the stations, y' = dy/ds of the wave."""
        s = self._grid[4]
        B = 0.5 * self.amplitude / (1.0 + self.epsilon)
        k = 2.0 * math.pi / self.wavelength
        ph = k * s - theta
        dy = B * (np.sin(ph) / self.length + (s / self.length + self.epsilon) * k * np.cos(ph))
        return -np.sqrt(1.0 - dy * dy), dy


@dataclass(frozen=True)
class RigidPlate:
    """Rigid flat plate heaving and pitching about a pivot.

    h(t) = heave sin(theta), pitch(t) = incidence + pitch sin(theta + phase), angles in radians,
    nose-up positive (the head, at +x, rises). The pivot sits ``pivot`` chords behind the head and is
    the reference point's lateral offset: the plate's reference point is the pivot's mean position.
    ``incidence`` (a constant angle of attack) serves the steady and Wagner checks.
    """

    length: float
    heave: float
    pitch: float
    phase: float
    pivot: float
    panels: int
    incidence: float = 0.0
    stations: tuple[float, ...] | None = None  # arc lengths / L of the shape's points; None: the nodes

    lateral_recoil = False  # the heave is prescribed

    @property
    def amplitude(self) -> float:
        """The plate's amplitude input is its heave h0 (m)."""
        return self.heave

    def with_amplitude(self, amplitude: float) -> RigidPlate:
        return self if amplitude == self.heave else replace(self, heave=amplitude)

    def tail_excursion(self) -> float:
        """Peak-to-peak lateral excursion of the trailing edge (m), over TAIL_PHASES phases of a period:
        h0 sin(theta) + (pivot - 1) L sin(incidence + p0 sin(theta + phase))."""
        theta = np.linspace(0.0, 2.0 * math.pi, TAIL_PHASES)
        y = np.array([self.shape(th, 0.0)[1][-1] for th in theta])
        return float(y.max() - y.min())

    def moment_point(self, theta: float) -> tuple[float, float]:
        """The pivot, which heaves with the plate: (0, h0 sin theta) from the reference point."""
        return 0.0, self.heave * math.sin(theta)

    def shape(self, theta: float, omega: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        L, N = self.length, self.panels
        xi = (self.pivot - _fractions(N, self.stations)) * L  # chord coordinate, head positive
        h = self.heave * math.sin(theta)
        h_dot = self.heave * math.cos(theta) * omega
        a = self.incidence + self.pitch * math.sin(theta + self.phase)
        a_dot = self.pitch * math.cos(theta + self.phase) * omega
        ca, sa = math.cos(a), math.sin(a)
        x = xi * ca
        y = h + xi * sa
        u = -xi * sa * a_dot
        v = h_dot + xi * ca * a_dot
        return x, y, u, v

    def tangents(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        """(-cos a, -sin a) at every station, a the pitch angle (nose-up positive)."""
        a = self.incidence + self.pitch * math.sin(theta + self.phase)
        n = _fractions(self.panels, self.stations).shape[0]
        return np.full(n, -math.cos(a)), np.full(n, -math.sin(a))
