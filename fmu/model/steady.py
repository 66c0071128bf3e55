"""Run a simulation to its periodic steady state and summarise it (a :class:`.results.CaseResult`).

The runner steps a :class:`.simulation.Simulation` a beat period at a time and gives each period to
the steady-state judge (:mod:`.judge`: the Aitken residual of the period means, and the statistical
judgement of a run that fluctuates without drift). It never judges steady before every transient of
the run itself is over: no period counts before the first wake vortices have reached
``numerics.wake_cutoff`` and frozen, and the judgement starts afresh once they have (the period
means before the freeze are discarded). It stops once the judge says so, or at
``numerics.max_periods`` with ``converged: false``.

The statistical judgement needs 2 x NOISE_WINDOW = 40 periods of its own: a very slow swimmer (the
laminar runs at A* = 0.025, U ~ 0.01 f L) may be judged on it before its wake has reached the
cutoff, which can take hundreds of periods with 10^4 free vortices. That is safe because the
freeze itself no longer moves the forces: the period-mean thrust of a towed plate with cutoffs 10 L
and 40 L agrees to 3e-6, of a towed swimmer to 2e-4 (docs/BENCHMARKS.md, "Panel-method numerics"),
far inside such runs' tolerance. The result of a statistical judgement is the mean over the last
NOISE_WINDOW periods. A simulation that fails (non-finite state, a coupling that does not converge)
also returns a result, with ``converged: false`` and the reason in ``failure``; nothing raises out
of run().

Accelerated start (``accelerate=True``, the default for free swimmers). The approach to steady
speed is slow because of the body's axial inertia (a thin body has no axial added mass). The run
therefore starts at the steady speed small-amplitude linear theory predicts (:mod:`.linear`; from
rest where it predicts none), with the axial inertia lowered to FAST_MASS rho L^2, runs until nearly
steady (judged against FAST_TOLERANCE x tolerance), then restores it and runs to steady state, from
the wake and speed it has reached. The inertia is lowered only where that lowers it at least
FAST_GAIN-fold (M >= FAST_GAIN x FAST_MASS rho L^2); a lighter body starts at the predicted speed
with its true inertia. The approach's time scales with the inertia, while a fast start costs a phase
of its own, judged before the true one begins: for a body only a little heavier than FAST_MASS the
first phase saves less than it costs. Measured (2026-12-24, the skin-friction preset's 20 cases at
A* = 0.025, M / (rho L^2) = 0.0125, default model): 145 s of case time with a fast start, 46 s
without. Those slow swimmers' wake never reaches its cutoff, so the fast phase can end only by the
judge's stationary window (2 x NOISE_WINDOW periods) and the true one needs as many again, while the
direct wake sum grows with the square of the periods run. The fast phase judges without waiting for
the wake's cutoff (its periods all count as settled): it only brings the speed near its limit, and the
true-mass phase waits for the cutoff before it judges (since 0.3.2; before, the slowest pressure-drag
case spent 40 periods in it instead of 8). The lateral inertia keeps the
true mass throughout: the lateral recoil, and with it the steady speed, depends on
M / (m_added + M). A cold start (``accelerate=False``: from rest, true inertia) gives the same St
within 0.5 % (tests/fmu/model/test_steady.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .judge import NOISE_WINDOW, SteadyJudge, Verdict  # noqa: F401  (NOISE_WINDOW: the docstring's)
from .results import CaseResult
from .schema import Spec

if TYPE_CHECKING:  # the panel solver (numba) is imported by run(), not for a linear answer
    from .progress import WorkEstimate
    from .simulation import Simulation

FAST_MASS = 0.01  # M / (rho L^2) of the accelerated first phase
FAST_TOLERANCE = 10.0  # the first phase stops at this multiple of the tolerance
FAST_GAIN = 2.0  # a fast start only where it lowers the axial inertia at least this many times

Progress = Callable[[float, str], None]


def first_harmonic(t: np.ndarray, f: np.ndarray, omega: float) -> complex:
    """Complex amplitude X of f(t) ~ Im(X exp(i omega t)) over whole periods sampled uniformly."""
    return complex(2j * np.mean(f * np.exp(-1j * omega * t)))


def _predicted_speed(spec: Spec) -> float | None:
    """The small-amplitude linear theory's steady speed (m/s) for a warm start; None where it has no
    self-propelled state (the run then starts from rest)."""
    from .linear import linear_result

    try:
        linear = linear_result(spec)
    except (ValueError, ArithmeticError):
        return None
    U = linear.U
    return float(U) if linear.converged and U is not None and math.isfinite(U) and U > 0 else None


AT_REST = (
    "the gait moves no point of the body (zero tail excursion), so it makes no thrust and a free "
    "swimmer started from rest stays at rest: U = 0 m/s, St undefined; nothing was simulated"
)


def _beats_not(spec: Spec) -> bool:
    """Whether the gait moves no point of the body (a wave of zero amplitude, a plate neither heaving
    nor pitching): its tail excursion is zero."""
    from .gaits import gait_from_spec

    return gait_from_spec(spec).tail_excursion() == 0.0


def _at_rest(spec: Spec) -> CaseResult:
    """A free swimmer whose gait does not move, started from rest: the steady state is known at once,
    rest (no flow, no force, no drag), so no run is made."""
    return CaseResult.build(
        spec,
        frequency=spec.gait.frequency,
        amplitude=0.0,
        periods=0,
        converged=True,
        residual=0.0,
        U=0.0,
        thrust=0.0,
        drag=0.0,
        power=0.0,
        note=AT_REST,
    )


def run(
    spec: Spec,
    progress: Progress | None = None,
    accelerate: bool = True,
    initial_speed: float | None = None,
    keep_simulation: bool = False,
    stop: Callable[[], bool] | None = None,
    observe: Callable[[Simulation], None] | None = None,
) -> CaseResult:
    """Run ``spec`` to steady state; return its result.

    progress: called after each period with (an estimate of the fraction of the work done, monotone,
        at most 0.99: :class:`.progress.WorkEstimate`, and a message).
    accelerate: for free swimmers, start at the speed small-amplitude linear theory predicts and
        with a lowered axial mass first (see module docstring); False: a cold start from rest.
    initial_speed: forward speed at t = 0 (m/s; default: the prediction when accelerating, else 0;
        the towed speed for a towed run).
    ``numerics.method = "linear"`` answers from linear theory (:func:`.linear.linear_result`) at once.
    keep_simulation: keep the Simulation in the result (``result.simulation``, never in its document),
        for figures and time series.
    stop: asked before every solver step; once it answers True the run ends there, with the means
        of the complete periods so far, ``failure`` saying it was interrupted and the extra field
        ``interrupted`` True (the CLI's Ctrl-C: a request honoured between steps, never an exception
        raised inside the numerics).
    observe: called with the Simulation after every solver step (a wake recorder for an animation:
        flexswim.fmu.studies.animation.WakeRecorder).

    A run whose flow solution becomes non-finite, or whose coupling does not converge, is run again
    once from its start with REFINE_FACTOR times the steps per period (BREAKDOWNS, below: a time-step
    instability of the slowest, lightest swimmers). The result then carries the extra field
    ``refinement``, which says so: the finer run's result (its ``spec`` has the finer step) unless that
    one breaks down too, else the first run's, with both failures.

    ``numerics.extrapolation = "richardson"`` runs the case at ``panels`` and at 2 x ``panels``
    elements and extrapolates its means to N -> inf (:mod:`.richardson`).
    """
    t_wall = time.perf_counter()
    if spec.numerics.method == "linear":
        from .linear import linear_result

        result = linear_result(spec)
        result.wall_time = time.perf_counter() - t_wall
        return result
    if spec.motion.type == "free" and not initial_speed and _beats_not(spec):
        result = _at_rest(spec)
        result.wall_time = time.perf_counter() - t_wall
        return result
    if spec.numerics.extrapolation == "richardson":
        from .richardson import extrapolated

        plain = dict(accelerate=accelerate, initial_speed=initial_speed, stop=stop)
        result = extrapolated(spec, run, progress, keep_simulation=keep_simulation, observe=observe, **plain)
        result.wall_time = time.perf_counter() - t_wall
        return result
    if accelerate and initial_speed is None and spec.motion.type == "free":
        initial_speed = _predicted_speed(spec)
    attempt = (accelerate, initial_speed, keep_simulation, stop, observe)
    told = _Monotone(progress)
    result = _run_once(spec, told.first if progress is not None else None, *attempt)
    finer = _refined(spec, result)
    if finer is not None:
        first = result
        told.label = f"again at steps_per_period = {finer.numerics.steps_per_period}: "
        result = _run_once(finer, told.again if progress is not None else None, *attempt)
        note = f"{first.failure}; run again at steps_per_period = {finer.numerics.steps_per_period}"
        if _breakdown(result):  # both broke down: the requested numerics' result, with the retry's failure
            result, note = first, f"{note}, which failed too: {result.failure}"
        result = result.model_copy(update={"refinement": note})
    result.wall_time = time.perf_counter() - t_wall
    return result


class _Monotone:
    """The progress of a run and of its refined repetition as one monotone fraction: the repetition's
    fraction counts from where the first attempt stopped (to 0.99 at most)."""

    def __init__(self, progress: Progress | None):
        self.progress, self.last, self.label = progress, 0.0, ""

    def first(self, fraction: float, message: str) -> None:
        assert self.progress is not None
        self.last = fraction
        self.progress(fraction, message)

    def again(self, fraction: float, message: str) -> None:
        assert self.progress is not None
        self.progress(min(0.99, self.last + (1.0 - self.last) * fraction), self.label + message)


# A run whose flow solution becomes non-finite, or whose coupling of the flow and Newton's law does not
# converge, is run again once with REFINE_FACTOR times its steps per period. Measured (skin-friction
# preset, default model, A* = 0.2, Sw = 10-100, U ~ 0.03 f L, M / (rho L^2) = 0.0125): at T/40 three
# cases grew a step-to-step oscillation of the speed until the flow solution was non-finite; at T/80
# all three converge (St 6.509, 2.654, 3.091), within 0.03-0.4 % of T/160 where that finishes. Since
# 0.3.2 (no fast start for such light bodies: FAST_GAIN) the same instability shows as a coupling
# that does not converge (A* = 0.2, alpha = 16, Sw = 10: after 15 periods at T/40; converged at
# T/80, St 6.564). A coupling failure at A* = 0.025 (the wake's vortices at the slow body) fails
# again at T/80 (three cases of that preset, 2026-12-24), but no longer costs much (3 s): it is
# repeated as well.
REFINE_FACTOR = 2
BREAKDOWNS = ("non-finite", "coupling of the flow and Newton's law did not converge")


def _refined(spec: Spec, result: CaseResult) -> Spec | None:
    """The spec to run again after a numerical breakdown (module constants), or None: no failure, an
    interruption, another kind of failure, or no finer step allowed (the schema's bound)."""
    if not _breakdown(result):
        return None
    try:
        return spec.with_numerics(steps_per_period=REFINE_FACTOR * spec.numerics.steps_per_period)
    except ValueError:  # past the schema's bound on steps_per_period
        return None


def _breakdown(result: CaseResult) -> bool:
    """Whether a run ended in a numerical breakdown (BREAKDOWNS; an interruption is none)."""
    failure = result.failure
    if failure is None or getattr(result, "interrupted", False):
        return False
    return any(b in failure for b in BREAKDOWNS)


def _run_once(
    spec: Spec,
    progress: Progress | None,
    accelerate: bool,
    initial_speed: float | None,
    keep_simulation: bool,
    stop: Callable[[], bool] | None,
    observe: Callable[[Simulation], None] | None,
) -> CaseResult:
    """One run of ``spec`` from its start to steady state (or failure, or max_periods)."""
    t_wall = time.perf_counter()
    from .simulation import Simulation

    sim = Simulation(spec, initial_speed=initial_speed)
    approach = _Approach(sim, accelerate, progress, stop, observe)
    approach.run()
    v = approach.verdict
    converged = approach.failure is None and not approach.fast and v.done and v.converged
    extras: dict[str, Any] = {"interrupted": True} if approach.interrupted else {}
    if approach.fast or approach.fast_periods:  # the beat periods not physical (lowered axial mass)
        extras["fast_start_periods"] = approach.fast_periods or approach.periods
    result = summarise(
        sim, approach.periods, v.residual, converged, approach.failure, t_wall, v.window, extras
    )
    if keep_simulation:
        result._simulation = sim
    return result


class _Approach:
    """The beat periods of one run to steady state: the accelerated start (if any), then the true
    inertia; each period judged by a :class:`.judge.SteadyJudge` (module docstring)."""

    def __init__(
        self,
        sim: Simulation,
        accelerate: bool,
        progress: Progress | None,
        stop: Callable[[], bool] | None,
        observe: Callable[[Simulation], None] | None = None,
    ):
        spec = sim.spec
        L, rho = spec.body.length, spec.fluid.density
        fast_mass = FAST_MASS * rho * L * L
        self.sim, self.progress, self.stop, self.observe = sim, progress, stop, observe
        self.interrupted = False
        self.tolerance = spec.numerics.tolerance
        self.fast = accelerate and not sim.towed and spec.body.mass >= FAST_GAIN * fast_mass
        if self.fast:
            sim.mass = np.array([fast_mass, spec.body.mass])
        self.judge = SteadyJudge(FAST_TOLERANCE * self.tolerance if self.fast else self.tolerance)
        self.verdict = Verdict(False, False, math.inf)
        self.periods = 0  # beat periods run
        self.fast_periods = 0  # periods of the accelerated start (0: none, or still in it)
        self.failure: str | None = None
        self.estimate: WorkEstimate | None = None
        if progress is not None:
            from .progress import WorkEstimate

            self.estimate = WorkEstimate(spec, FAST_TOLERANCE * self.tolerance)

    def run(self) -> None:
        """Periods until the judge is done, max_periods or a failure (kept in ``failure``)."""
        from .simulation import SimulationFailed

        try:
            while self.periods < self.sim.spec.numerics.max_periods and not self._period():
                pass
        except SimulationFailed as exc:
            self.failure = str(exc)

    def _period(self) -> bool:
        """Run and judge one period; True once the run is to stop."""
        sim, n = self.sim, self.sim.spec.numerics.steps_per_period
        reached = sim.frozen_vortices > 0
        for _ in range(n):
            if self.stop is not None and self.stop():
                self.interrupted = True
                self.failure = f"interrupted after {self.periods} complete periods (t = {sim.t:.4g} s)"
                return True
            sim.step()
            if self.observe is not None:
                self.observe(sim)
        if not self.fast and not reached and sim.frozen_vortices > 0:
            # The first wake vortices froze during this period: a transient of the run itself.
            # Judge the steady state only on the periods after it.
            self.judge = SteadyJudge(self.tolerance)
        q = sim.record("thrust") if sim.towed else sim.record("U")
        k = self.periods
        # The fast start only brings the speed near its limit (FAST_TOLERANCE): it need not wait for the
        # wake's cutoff, which the true-mass phase waits for before it judges (module docstring).
        settled = self.fast or sim.frozen_vortices > 0
        self.judge.add_period(q[1 + k * n : 1 + (k + 1) * n], settled=settled)
        self.periods += 1
        self._report()
        self.verdict = v = self.judge.verdict()
        if not v.done:
            return False
        if self.fast:  # as steady as it gets with the lowered mass: go on with the true inertia
            self.fast, self.fast_periods = False, self.periods
            sim.mass = np.array([sim.spec.body.mass, sim.spec.body.mass])
            self.judge = SteadyJudge(self.tolerance)
            self.verdict = Verdict(False, False, math.inf)
            return False
        if not v.converged and v.noise is not None:
            quantity = "thrust [N/m]" if sim.towed else "speed U [m/s]"
            self.failure = v.noise.replace("the mean of the last", f"the mean {quantity} over the last")
        return True

    def _report(self) -> None:
        if self.progress is None or self.estimate is None:
            return
        k, residual = self.periods, self.judge.residual
        label = "fast start, " if self.fast else ""
        self.progress(
            self.estimate.update(k, self.fast, residual), f"{label}period {k}: residual {residual:.1e}"
        )


def summarise(
    sim: Simulation,
    periods: int,
    residual: float,
    converged: bool,
    failure: str | None,
    t_wall: float,
    window: int = 1,
    extras: dict | None = None,
) -> CaseResult:
    """The steady-state result: means over the last ``window`` complete periods (1, or the
    statistical window of a stationary but fluctuating run)."""
    spec = sim.spec
    n = spec.numerics.steps_per_period
    f = sim.inputs.frequency
    fields: dict[str, Any] = {}
    if periods >= 1:
        rec = sim.records()
        k = periods - 1
        w = min(window, periods)
        seg = slice(1 + (k + 1 - w) * n, 1 + (k + 1) * n)
        last = slice(1 + k * n, 1 + (k + 1) * n)
        fields = dict(
            U=float(rec["U"][seg].mean()),
            thrust=float(rec["thrust"][seg].mean()),
            drag=float(rec["drag"][seg].mean()),
            power=float(rec["power"][seg].mean()),
            averaged_periods=w,
            V_amplitude=0.5 * float(np.ptp(rec["V"][last])),
        )
        if sim.towed:
            fields["lift_amplitude"] = abs(
                first_harmonic(rec["t"][last], rec["lateral_force"][last], 2.0 * math.pi * f)
            )
            # against the beat phase theta (the heave's h0 sin theta, the wave's sin(k s - theta))
            fields["moment_harmonic"] = first_harmonic(rec["theta"][last], rec["moment"][last], 1.0)
        if not converged and failure is None:
            failure = _not_steady(sim, periods, residual)
    result = CaseResult.build(
        spec,
        frequency=f,
        amplitude=sim.gait.with_amplitude(sim.inputs.amplitude).tail_excursion(),
        periods=periods,
        residual=residual,
        converged=converged,
        failure=failure,
        **fields,
        **(extras or {}),
    )
    result.wall_time = time.perf_counter() - t_wall
    return result


def _not_steady(sim: Simulation, periods: int, residual: float) -> str:
    """Why a run that did not fail is not steady after ``periods`` (max_periods)."""
    spec = sim.spec
    text = (
        f"not steady after {periods} periods (max_periods): residual {residual:.3g} "
        f"vs tolerance {spec.numerics.tolerance:g}"
    )
    if sim.frozen_vortices == 0:
        text += (
            f"; the wake has not reached its cutoff ({spec.numerics.wake_cutoff:g} body lengths "
            "behind the tail) yet, and a steady state is judged only after it has"
        )
    return text
