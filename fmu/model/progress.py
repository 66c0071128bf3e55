"""The progress of a steady-state run (:func:`.steady.run`) as an estimate of the work done.

What it replaces. The runner used to report, after each period, the larger of the share of
``max_periods`` used and the residual's approach to the tolerance on a log scale, made monotone and
capped at 0.99. Two things made it sit at 99 % for most of a run: the residual of a phase's second
period has no ratio yet (r = 0 in Aitken's estimate) and may be accidentally tiny, and the
accelerated start judges against FAST_TOLERANCE x the tolerance; the running maximum then held the
fraction at 0.99 through the rest of the fast start and the whole true-mass phase (at small
amplitude, most of the run). The CLI's bar and the service's job progress both showed it.

The estimate: fraction = k / (k + periods left), made monotone, capped at 0.99 (the run's end is
1), and never below the share of ``max_periods`` used. Periods left, after period k:

- in the current phase: from the geometric decay of the residual, log(r / tol) / rate, the rate
  fitted over the last RATE_WINDOW residuals of the phase (its first two are skipped: no ratio
  yet), plus the STEADY_PERIODS the residual must stay below the tolerance; MIN_PERIODS while no
  rate is known, k (as if half done) while the residual does not decay;
- after a fast start, MIN_PERIODS more for the true-mass phase;
- at least until the first wake vortices can have reached ``numerics.wake_cutoff`` (no steady state
  is declared before): cutoff x L x f / U periods, U the towed speed or linear theory's estimate.
"""

from __future__ import annotations

import math

from .judge import MIN_PERIODS, STEADY_PERIODS
from .schema import Spec

RATE_WINDOW = 6  # residuals the decay rate is fitted over


def wake_periods(spec: Spec) -> float | None:
    """Beat periods until the first wake vortices are ``wake_cutoff`` body lengths behind the tail
    (they stay about where they were shed while the body moves on at U); None where U is unknown
    or zero (a tethered swimmer's wake never gets there)."""
    if spec.motion.type == "towed":
        U: float | None = spec.motion.speed
    else:
        from .linear import linear_result

        try:
            U = linear_result(spec).U
        except (ValueError, ArithmeticError):
            U = None
    if U is None or not math.isfinite(U) or U <= 0:
        return None
    return spec.numerics.wake_cutoff * spec.body.length * spec.gait.frequency / U


class WorkEstimate:
    """The fraction of a steady-state run done, updated after each period (module docstring).

    ``fast_tolerance``: the tolerance the runner's accelerated start is judged against.
    """

    def __init__(self, spec: Spec, fast_tolerance: float):
        self.max_periods = spec.numerics.max_periods
        self.tolerance = spec.numerics.tolerance
        self.fast_tolerance = fast_tolerance
        self.wake = wake_periods(spec)
        self.fraction = 0.0
        self._phase: bool | None = None  # True: the fast start
        self._logs: list[float] = []  # log residuals of the current judgement, from its start

    def update(self, k: int, fast: bool, residual: float) -> float:
        """After period k (from 1) of the fast start (``fast``) or the true-mass phase, with the
        judgement's residual (inf when it has just started afresh): the fraction done, in [0, 0.99]."""
        if fast != self._phase or not math.isfinite(residual):
            self._logs = []  # a new judgement: the true-mass phase, or a restart after the wake froze
            self._phase = fast
        self._logs.append(math.log(residual) if 0 < residual < math.inf else math.nan)
        left = self.periods_left(k, fast, residual)
        estimate = max(k / (k + left) if left > 0 else 0.99, k / self.max_periods)
        self.fraction = min(max(self.fraction, estimate), 0.99)
        return self.fraction

    def periods_left(self, k: int, fast: bool, residual: float) -> float:
        """Estimated periods still to run after period k (see the module docstring)."""
        tol = self.fast_tolerance if fast else self.tolerance
        logs = [x for x in self._logs[2:] if math.isfinite(x)][-RATE_WINDOW:]
        if not math.isfinite(residual) or len(logs) < 2:
            left = float(MIN_PERIODS)
        elif residual < tol:
            below = 0
            for x in reversed(logs):
                if x >= math.log(tol):
                    break
                below += 1
            left = float(max(STEADY_PERIODS - below, 1))
        else:
            n = len(logs)
            mean_i, mean_x = (n - 1) / 2, sum(logs) / n
            slope = sum((i - mean_i) * (x - mean_x) for i, x in enumerate(logs)) / sum(
                (i - mean_i) ** 2 for i in range(n)
            )
            left = math.log(residual / tol) / -slope + STEADY_PERIODS if slope < 0 else float(k)
        if fast:
            left += MIN_PERIODS
        if self.wake is not None:
            left = max(left, self.wake + 1 - k)
        return min(left, max(self.max_periods - k, 0))
