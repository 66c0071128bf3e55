"""Run a simulation to its periodic steady state and summarise it (the Results of INTERFACES.md).

Steady state is judged on period means: of the forward speed U for a free swimmer, of the thrust for
a towed one. After each beat period the residual is the change of that mean from the previous
period, relative to the larger of the mean itself and the period's oscillation amplitude (so a
mean that is near zero, like the thrust at slip ~ 1, is judged against its own swing). The run has
converged once the residual stayed below ``numerics.tolerance`` for ``STEADY_PERIODS``
consecutive periods, and it stops then, or at ``numerics.max_periods`` with ``converged: false``.
A simulation that fails (a non-finite state) also returns a result, with ``converged: false`` and
the reason in ``failure``; it never raises out of the runner.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from . import __version__
from .schema import Spec
from .simulation import Simulation, SimulationFailed

STEADY_PERIODS = 3
MIN_PERIODS = 5

Progress = Callable[[float, str], None]


def period_mean(series: np.ndarray, steps_per_period: int, k: int) -> float:
    """Mean of the k-th complete period of a per-step series whose sample 0 is t = 0."""
    return float(series[1 + k * steps_per_period : 1 + (k + 1) * steps_per_period].mean())


def first_harmonic(t: np.ndarray, f: np.ndarray, omega: float) -> complex:
    """Complex amplitude X of f(t) ~ Im(X exp(i omega t)) over whole periods sampled uniformly."""
    return complex(2j * np.mean(f * np.exp(-1j * omega * t)))


def tail_excursion(sim: Simulation) -> float:
    """Peak-to-peak lateral excursion A of the tail over a period (m): the wave's A, or the plate's."""
    spec = sim.spec
    if spec.gait.type == "wave":
        return spec.gait.amplitude
    theta = np.linspace(0.0, 2.0 * math.pi, 721)
    y = np.array([sim.gait.shape(th, 0.0)[1][-1] for th in theta])
    return float(y.max() - y.min())


def run(spec: Spec, progress: Progress | None = None, initial_speed: float | None = None) -> dict:
    """Run ``spec`` to steady state; return the result document (JSON-ready)."""
    t_wall = time.perf_counter()
    sim = Simulation(spec, initial_speed=initial_speed)
    n = spec.numerics.steps_per_period
    means: list[float] = []
    residual = math.inf
    calm = 0
    failure = None
    try:
        for k in range(spec.numerics.max_periods):
            for _ in range(n):
                sim.step()
            rec = sim.records()
            q = rec["thrust"] if sim.towed else rec["U"]
            seg = q[1 + k * n : 1 + (k + 1) * n]
            means.append(float(seg.mean()))
            if k >= 1:
                scale = max(abs(means[-1]), 0.5 * float(seg.max() - seg.min()), 1e-300)
                residual = abs(means[-1] - means[-2]) / scale
                calm = calm + 1 if residual < spec.numerics.tolerance else 0
            if progress is not None:
                progress((k + 1) / spec.numerics.max_periods, f"period {k + 1}: residual {residual:.2e}")
            if k + 1 >= MIN_PERIODS and calm >= STEADY_PERIODS:
                break
    except SimulationFailed as exc:
        failure = str(exc)
    return summarise(sim, means, residual, calm >= STEADY_PERIODS and failure is None, failure, t_wall)


def summarise(
    sim: Simulation,
    means: list[float],
    residual: float,
    converged: bool,
    failure: str | None,
    t_wall: float,
) -> dict:
    """The steady-state result from the last complete period of a simulation."""
    spec = sim.spec
    n = spec.numerics.steps_per_period
    rec = sim.records()
    periods = len(means)
    L, rho, nu = spec.body.length, spec.fluid.density, spec.fluid.viscosity
    f = sim.inputs.frequency
    A = tail_excursion(sim)
    result: dict = {
        "St": None,
        "Re": None,
        "Sw": 2.0 * math.pi * f * A * L / nu,
        "A_star": A / L,
        "U": None,
        "thrust": None,
        "drag": None,
        "periods": periods,
        "converged": bool(converged),
        "residual": residual if math.isfinite(residual) else None,
        "failure": failure,
        "spec": spec.model_dump(mode="json"),
        "version": __version__,
    }
    if periods >= 1:
        k = periods - 1
        U = period_mean(rec["U"], n, k)
        result.update(
            U=U,
            thrust=period_mean(rec["thrust"], n, k),
            drag=period_mean(rec["drag"], n, k),
            Re=abs(U) * L / nu,
            St=f * A / U if U > 0 else None,
        )
        if sim.towed and U > 0:
            q = 0.5 * rho * U * U * L
            seg = slice(1 + k * n, 1 + (k + 1) * n)
            lift = first_harmonic(rec["t"][seg], rec["lateral_force"][seg], 2.0 * math.pi * f)
            result["thrust_coefficient"] = result["thrust"] / q
            result["lift_coefficient_amplitude"] = abs(lift) / q
        if not converged and failure is None:
            result["failure"] = (
                f"not steady after {periods} periods (max_periods): residual {residual:.3g} "
                f">= tolerance {spec.numerics.tolerance:g}"
            )
    result["wall_time"] = time.perf_counter() - t_wall
    return result
