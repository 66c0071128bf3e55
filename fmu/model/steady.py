"""Run a simulation to its periodic steady state and summarise it (see :class:`.results.CaseResult`).

Steady state is judged on period means: of the forward speed U for a free swimmer, of the thrust
for a towed one. After each beat period the residual estimates how far the mean still is from its
limit, relative to the larger of the mean and the period's oscillation amplitude: the last change
of the mean divided by (1 - r), r the ratio of the last two changes (Aitken's estimate for a
geometric approach; r is clipped to [0, 0.95], so a slow approach is never mistaken for a
converged one). The run has converged once the residual stayed below ``numerics.tolerance`` for
STEADY_PERIODS consecutive periods (and at least MIN_PERIODS periods were run) after every transient
of the run itself: never before the first wake vortices have reached ``numerics.wake_cutoff`` and
frozen (their freeze is judged afresh: the period means before it are discarded); it stops then, or
at ``numerics.max_periods`` with ``converged: false``. The one exception is the statistical judgement
below, which needs 2 x NOISE_WINDOW = 40 periods of its own: a very slow swimmer (the laminar runs at
A* = 0.025, U ~ 0.01 f L) may be judged on it before its wake has reached the cutoff, which can take
hundreds of periods with 10^4 free vortices. That is safe because the freeze itself no longer moves
the forces: the period-mean thrust of a towed plate with cutoffs 10 L and 40 L agrees to 3e-6, of a
towed swimmer to 2e-4 (docs/BENCHMARKS.md, "Panel-method numerics"), far inside such runs'
tolerance. A run whose period means fluctuate without drift is judged statistically instead (see
_Phase.stationary): the result is then the mean over
the last NOISE_WINDOW periods, converged when its standard error is within the tolerance.
A simulation that fails (non-finite state, Newton coupling that does not converge) also returns a
result, with ``converged: false`` and the reason in ``failure``; nothing raises out of run().

Accelerated start (``accelerate=True``, the default for free swimmers). The approach to steady
speed is slow because of the body's axial inertia (a thin body has no axial added mass). The run
therefore starts at the steady speed small-amplitude linear theory predicts (:mod:`.linear`; from
rest where it predicts none), with the axial inertia lowered to FAST_MASS rho L^2 (when the mass
is larger), runs until nearly steady (residual below FAST_TOLERANCE x tolerance), then restores it
and runs to steady state, from the wake and speed it has reached. The lateral inertia keeps the
true mass throughout: the lateral recoil, and with it the steady speed, depends on
M / (m_added + M). A cold start (``accelerate=False``: from rest, true inertia) gives the same St
within 0.5 % (tests/fmu/model/test_steady.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from . import __version__
from .results import RESULT_FIELDS, TOWED_FIELDS  # noqa: F401  (re-exported: the result contract)
from .schema import Spec

if TYPE_CHECKING:  # the panel solver (numba) is imported by run(), not for a linear answer
    from .simulation import Simulation

STEADY_PERIODS = 3
MIN_PERIODS = 5
NOISE_WINDOW = 20
FAST_MASS = 0.01  # M / (rho L^2) of the accelerated first phase
FAST_TOLERANCE = 10.0  # the first phase stops at this multiple of the tolerance

Progress = Callable[[float, str], None]


def first_harmonic(t: np.ndarray, f: np.ndarray, omega: float) -> complex:
    """Complex amplitude X of f(t) ~ Im(X exp(i omega t)) over whole periods sampled uniformly."""
    return complex(2j * np.mean(f * np.exp(-1j * omega * t)))


def tail_excursion(sim: Simulation) -> float:
    """Peak-to-peak lateral excursion A of the tail over a period (m): the wave's A, or the plate's."""
    spec = sim.spec
    if spec.gait.type == "wave":
        return sim.inputs.amplitude
    theta = np.linspace(0.0, 2.0 * math.pi, 721)
    y = np.array([sim.gait.shape(th, 0.0)[1][-1] for th in theta])
    return float(y.max() - y.min())


def steady_residual(means: list[float], swing: float) -> float:
    """Estimated relative distance of the last period mean from its limit (see module docstring)."""
    if len(means) < 2:
        return math.inf
    d1 = means[-1] - means[-2]
    r = 0.0
    if len(means) >= 3 and means[-2] != means[-3]:
        r = min(max(d1 / (means[-2] - means[-3]), 0.0), 0.95)
    scale = max(abs(means[-1]), swing, 1e-300)
    return abs(d1) / (1.0 - r) / scale


class _Phase:
    """Period-by-period bookkeeping of one approach to steady state."""

    def __init__(self, tolerance: float):
        self.tolerance = tolerance
        self.means: list[float] = []
        self.residual = math.inf
        self.calm = 0

    def add(self, seg: np.ndarray) -> None:
        self.means.append(float(seg.mean()))
        self.residual = steady_residual(self.means, 0.5 * float(seg.max() - seg.min()))
        self.calm = self.calm + 1 if self.residual < self.tolerance else 0

    @property
    def steady(self) -> bool:
        return len(self.means) >= MIN_PERIODS and self.calm >= STEADY_PERIODS

    def stationary(self) -> tuple[bool, str | None]:
        """Is the approach over although the residual criterion is not met? (statistical test)

        Over the last NOISE_WINDOW periods: no significant linear trend (|slope| < 2 standard
        errors). Then the mean over the window estimates the steady mean with the standard error
        std / sqrt(window): below the tolerance (relative) it counts as converged, else the run
        stops unconverged with the scatter as its reason (e.g. a body that barely moves, whose mean
        speed is a small difference of wake-driven fluctuations). Returns (stop, failure).
        """
        w = NOISE_WINDOW
        if len(self.means) < 2 * w:
            return False, None
        y = np.asarray(self.means[-w:])
        x = np.arange(w, dtype=float)
        slope, icpt = np.polyfit(x, y, 1)
        resid = y - (slope * x + icpt)
        se_slope = math.sqrt(float(resid @ resid) / (w - 2) / float(((x - x.mean()) ** 2).sum()))
        if abs(slope) >= 2 * se_slope:
            return False, None
        scale = max(abs(float(y.mean())), 1e-300)
        se_mean = float(y.std(ddof=1)) / math.sqrt(w) / scale
        self.residual = se_mean
        self.window = w
        if se_mean <= self.tolerance:
            return True, None
        return True, (
            f"stationary but noisy: the mean of the last {w} periods, {y.mean():.4g}, has a standard "
            f"error of {se_mean:.2%} > tolerance {self.tolerance:g} (no significant drift)"
        )

    window = 1  # periods averaged for the result


def _predicted_speed(spec: Spec) -> float | None:
    """The small-amplitude linear theory's steady speed (m/s) for a warm start; None where it has no
    self-propelled state (the run then starts from rest)."""
    from .linear import linear_result

    try:
        linear = linear_result(spec)
    except (ValueError, ArithmeticError):
        return None
    U = linear.get("U")
    return float(U) if linear.get("converged") and U is not None and math.isfinite(U) and U > 0 else None


def run(
    spec: Spec,
    progress: Progress | None = None,
    accelerate: bool = True,
    initial_speed: float | None = None,
    keep_simulation: bool = False,
) -> dict:
    """Run ``spec`` to steady state; return the result document (JSON-ready).

    progress: called after each period with (an estimate of the fraction of the work done, monotone,
        at most 0.99: :class:`.progress.WorkEstimate`, and a message).
    accelerate: for free swimmers, start at the speed small-amplitude linear theory predicts and
        with a lowered axial mass first (see module docstring); False: a cold start from rest.
    initial_speed: forward speed at t = 0 (m/s; default: the prediction when accelerating, else 0;
        the towed speed for a towed run).
    ``numerics.method = "linear"`` answers from linear theory (:func:`.linear.linear_result`) at once.
    keep_simulation: also return the Simulation (under the key "simulation", not JSON) for plots.
    """
    t_wall = time.perf_counter()
    if spec.numerics.method == "linear":
        from .linear import linear_result

        result = linear_result(spec)
        result["wall_time"] = time.perf_counter() - t_wall
        return result
    if accelerate and initial_speed is None and spec.motion.type == "free":
        initial_speed = _predicted_speed(spec)
    from .simulation import Simulation, SimulationFailed

    sim = Simulation(spec, initial_speed=initial_speed)
    n = spec.numerics.steps_per_period
    L, rho = spec.body.length, spec.fluid.density
    fast_mass = FAST_MASS * rho * L * L
    phases = []
    if accelerate and not sim.towed and spec.body.mass > fast_mass:
        sim.mass = np.array([fast_mass, spec.body.mass])
        phases.append("fast")
    phases.append("true")
    tol = spec.numerics.tolerance
    phase = _Phase(FAST_TOLERANCE * tol if phases[0] == "fast" else tol)
    failure = None
    k = 0
    fast_periods = 0  # periods of the accelerated start (0: none)
    if progress is not None:
        from .progress import WorkEstimate

        estimate = WorkEstimate(spec)
    try:
        while k < spec.numerics.max_periods:
            reached = sim.frozen_vortices > 0
            for _ in range(n):
                sim.step()
            if phases[0] == "true" and not reached and sim.frozen_vortices > 0:
                # The first wake vortices froze during this period: a transient of the run itself.
                # Judge the steady state only on the periods after it.
                phase = _Phase(tol)
            q = sim.record("thrust") if sim.towed else sim.record("U")
            phase.add(q[1 + k * n : 1 + (k + 1) * n])
            if sim.frozen_vortices == 0:
                phase.calm = 0  # never steady before the wake has reached its cutoff
            k += 1
            if progress is not None:
                fast = phases[0] == "fast"
                label = "fast start, " if fast else ""
                progress(
                    estimate.update(k, fast, phase.residual),
                    f"{label}period {k}: residual {phase.residual:.1e}",
                )
            # The statistical judgement needs 2 x NOISE_WINDOW periods of its own: by then a wake that
            # moves at all has reached its cutoff; a very slow swimmer's may not have (see above).
            stop, noise = phase.stationary() if not phase.steady else (False, None)
            if stop and phases[0] == "fast":
                phase.calm = STEADY_PERIODS  # as steady as it gets: go on with the true inertia
            elif stop and noise is None:
                phase.calm = STEADY_PERIODS  # statistically steady: the window mean is the result
            elif stop:
                quantity = "thrust [N/m]" if sim.towed else "speed U [m/s]"
                failure = noise.replace("the mean of the last", f"the mean {quantity} over the last")
                break
            if phase.steady:
                if phases[0] == "fast":
                    fast_periods = k
                    phases.pop(0)
                    sim.mass = np.array([spec.body.mass, spec.body.mass])
                    phase = _Phase(tol)
                    continue
                break
    except SimulationFailed as exc:
        failure = str(exc)
    converged = failure is None and phases == ["true"] and phase.steady
    result = summarise(sim, k, phase.residual, converged, failure, t_wall, window=phase.window)
    if "fast" in phases or fast_periods:  # the beat periods not physical (lowered axial mass)
        result["fast_start_periods"] = fast_periods or k
    if keep_simulation:
        result["simulation"] = sim
    return result


def summarise(
    sim: Simulation,
    periods: int,
    residual: float,
    converged: bool,
    failure: str | None,
    t_wall: float,
    window: int = 1,
) -> dict:
    """The steady-state result: means over the last ``window`` complete periods (1, or the
    statistical window of a stationary but fluctuating run)."""
    spec = sim.spec
    n = spec.numerics.steps_per_period
    rec = sim.records()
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
        w = min(window, periods)
        seg = slice(1 + (k + 1 - w) * n, 1 + (k + 1) * n)
        U = float(rec["U"][seg].mean())
        result.update(
            U=U,
            thrust=float(rec["thrust"][seg].mean()),
            drag=float(rec["drag"][seg].mean()),
            averaged_periods=w,
            V_amplitude=0.5 * float(np.ptp(rec["V"][1 + k * n : 1 + (k + 1) * n])),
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
                f"vs tolerance {spec.numerics.tolerance:g}"
            )
            if sim.frozen_vortices == 0:
                result["failure"] += (
                    f"; the wake has not reached its cutoff ({spec.numerics.wake_cutoff:g} body lengths "
                    "behind the tail) yet, and a steady state is judged only after it has"
                )
    result["wall_time"] = time.perf_counter() - t_wall
    return result
