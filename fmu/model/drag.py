"""The parasitic drag law: pressure drag and skin friction on the swimmer, beside the inviscid flow.

    F_D = -0.5 rho (2L) U |U| (C_P + C_F),   C_F = (4/3) alpha / sqrt(Re),   Re = |U| L / nu

along x (N/m per span), opposing the motion. The reference area is 2L, both sides of the body;
alpha = 1 is the Blasius flat plate. The friction part is -(4/3) alpha rho sqrt(nu L) U |U|^(1/2),
finite (and C^1) as U -> 0. The time-stepping simulation (its Newton rows, linearised about the
iterate) and linear theory (the balance T(U) = -F_D(U)) both use :func:`parasitic_drag`.
"""

from __future__ import annotations

import math

import numpy as np


def parasitic_drag(
    U: float | np.ndarray, density: float, length: float, viscosity: float, cp: float, alpha: float
) -> tuple[float | np.ndarray, float | np.ndarray]:
    """The drag force along x (N/m, negative for U > 0) and its derivative dF/dU (kg/(m s)).

    U: forward speed (m/s), a number or an array (elementwise, the same formula).
    """
    k_f = (4.0 / 3.0) * alpha * density * math.sqrt(viscosity * length)
    if isinstance(U, np.ndarray):
        a = np.abs(U)
        root = np.sqrt(a)
    else:
        a = abs(U)
        root = math.sqrt(a)
    force = -density * length * cp * U * a - k_f * U * root
    slope = -2.0 * density * length * cp * a - 1.5 * k_f * root
    return force, slope


def drag_on(spec, U: float | np.ndarray, cp: float | None = None, alpha: float | None = None):
    """:func:`parasitic_drag` with the spec's fluid, length and drag coefficients (``cp``, ``alpha``:
    other values, as a co-simulation input sets them)."""
    return parasitic_drag(
        U,
        spec.fluid.density,
        spec.body.length,
        spec.fluid.viscosity,
        spec.drag.cp if cp is None else cp,
        spec.drag.alpha if alpha is None else alpha,
    )
