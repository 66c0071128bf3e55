"""The inextensible spine of the travelling wave, integrated along its arc length (numba).

Used by :class:`.gaits.TravellingWave`, which loads this module with its first shape.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .jit import kernel


class Quadrature(NamedTuple):
    """The spine's integrals: Gauss points s_q and weights w_q per break interval (rows), the nodes'
    arc lengths s_nodes (m), and the indices of the nodes (i_nodes) and of s = L/2 (i_mid) among the
    break points."""

    s_q: np.ndarray
    w_q: np.ndarray
    s_nodes: np.ndarray
    i_nodes: np.ndarray
    i_mid: int


class Wave(NamedTuple):
    """The travelling wave: amplitude A and wavelength lambda (m), head offset eps, body length L (m),
    and whether the shape is relative to the centroid (else to the spine point s = L/2)."""

    amplitude: float
    wavelength: float
    epsilon: float
    length: float
    centroid: bool


@kernel
def wave_shape(quad, wave, theta, omega):
    """Spine of the travelling wave relative to its reference point: x, y, u, v at the nodes.

    y = B (s/L + eps) sin(k s - theta), B = A / (2 (1 + eps)), k = 2 pi / lambda;
    x(s) - x(0) = -int_0^s sqrt(1 - y'^2) ds'; dx/dtheta = int_0^s y' y'_theta / sqrt(1 - y'^2),
    integrated on the Quadrature ``quad``. Velocities are omega * d/dtheta (theta: the beat phase).
    """
    s_q, w_q, s_nodes, i_nodes, i_mid = quad.s_q, quad.w_q, quad.s_nodes, quad.i_nodes, quad.i_mid
    amp, lam, eps, length, centroid = (
        wave.amplitude,
        wave.wavelength,
        wave.epsilon,
        wave.length,
        wave.centroid,
    )
    B = 0.5 * amp / (1.0 + eps)
    k = 2.0 * np.pi / lam
    nb = s_q.shape[0]
    x_all = np.zeros(nb + 1)
    xt_all = np.zeros(nb + 1)
    xm = 0.0
    xtm = 0.0
    ym = 0.0
    ytm = 0.0
    for i in range(nb):
        ax = 0.0
        at = 0.0
        for j in range(s_q.shape[1]):
            s = s_q[i, j]
            ph = k * s - theta
            env = s / length + eps
            sn = np.sin(ph)
            cs = np.cos(ph)
            dy = B * (sn / length + env * k * cs)
            dyt = B * (-cs / length + env * k * sn)
            c = np.sqrt(1.0 - dy * dy)
            g = dy * dyt / c
            wq = w_q[i, j]
            ax -= c * wq
            at += g * wq
            if centroid:
                xm -= (length - s) * c * wq
                xtm += (length - s) * g * wq
                ym += B * env * sn * wq
                ytm -= B * env * cs * wq
        x_all[i + 1] = x_all[i] + ax
        xt_all[i + 1] = xt_all[i] + at
    if centroid:
        x_ref, xt_ref, y_ref, yt_ref = xm / length, xtm / length, ym / length, ytm / length
    else:
        s = 0.5 * length
        ph = k * s - theta
        env = s / length + eps
        x_ref, xt_ref = x_all[i_mid], xt_all[i_mid]
        y_ref, yt_ref = B * env * np.sin(ph), -B * env * np.cos(ph)
    n = s_nodes.shape[0]
    x = np.empty(n)
    y = np.empty(n)
    u = np.empty(n)
    v = np.empty(n)
    for m in range(n):
        s = s_nodes[m]
        ph = k * s - theta
        env = s / length + eps
        x[m] = x_all[i_nodes[m]] - x_ref
        y[m] = B * env * np.sin(ph) - y_ref
        u[m] = omega * (xt_all[i_nodes[m]] - xt_ref)
        v[m] = omega * (-B * env * np.cos(ph) - yt_ref)
    return x, y, u, v
