"""The steady-state judge: when the period means of a run have reached their limit.

One judge for every caller: the steady-state runner (:mod:`.steady`), its work estimate
(:mod:`.progress`) and the FMU's ``residual`` and ``steady`` outputs all use :class:`SteadyJudge`
(or its residual, :func:`steady_residual`).

The judged quantity is a period mean: of the forward speed U for a free swimmer, of the thrust for a
towed one. After each period the residual estimates how far the mean still is from its limit,
relative to the larger of the mean and the period's oscillation amplitude: the last change of the
mean divided by (1 - r), r the ratio of the last two changes (Aitken's estimate for a geometric
approach; r is clipped to [0, 0.95], so a slow approach is never mistaken for a converged one).
The run is steady once the residual stayed below the tolerance for STEADY_PERIODS consecutive
periods, at least MIN_PERIODS periods were judged, and every period counted was ``settled`` (the
caller says which are: the runner counts none before the wake has reached its cutoff).

A run whose period means fluctuate without drift is judged statistically instead, over a window
that grows until its mean is known well enough or a bound is reached:

- The window opens once 2 x NOISE_WINDOW periods were judged and the last NOISE_WINDOW show no
  significant linear trend (|slope| < 2 standard errors); from then on it holds every period from
  its first on (a trend found later closes it, and it opens again on the last NOISE_WINDOW).
- The window's mean estimates the steady mean, with the standard error of an AR(1) series:
  std / sqrt(n) x sqrt((1 + r) / (1 - r)), r the window's lag-one autocorrelation r1 with its
  small-sample bias taken off (r = r1 + (1 + 4 r1) / n, the bias of the estimate about an estimated
  mean), clipped to [0, RHO_MAX]. Period means are correlated: the slowest laminar swimmers' r is
  about 0.4, where std / sqrt(n) alone understates the error 1.5-fold. Measured on AR(1) series at
  r = 0.4 and n = 20 (tests/fmu/model/test_judge.py): the interval mean +- 1.96 se covers the true
  mean in 0.91 of them (0.95 nominal; 0.77 with std / sqrt(n)), so the error is still somewhat
  understated in a short window. Relative to the mean, it is the residual.
- Within the tolerance the run has converged, its result averaged over the window
  (``averaged_periods``). Above it, the window grows by a period while the periods a mean within the
  tolerance needs, n (se / tolerance)^2, stay within NOISE_MAX_WINDOW; beyond that bound (or once
  the window reaches it) the run cannot converge at its cost bound, and the verdict says why and how
  long it would take (e.g. a body that barely moves, whose mean speed is a small difference of
  wake-driven fluctuations).

NOISE_MAX_WINDOW is a cost bound, chosen as such: a slow swimmer's wake never reaches its cutoff, so
the direct wake sum makes a run's cost grow as the cube of its periods. The paper preset's laminar
cases take 2-3 s for 40 periods, so one that ran to the bound (80 periods) would take about 20 s,
the preset's goal for its longest case (docs/BENCHMARKS.md, "The paper preset's wall time").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STEADY_PERIODS = 3
MIN_PERIODS = 5
NOISE_WINDOW = 20
NOISE_MAX_WINDOW = 3 * NOISE_WINDOW  # the statistical window's bound, periods (module docstring)
RHO_MAX = 0.9  # the lag-one autocorrelation the standard error allows for at most


def steady_residual(means: list[float], swing: float) -> float:
    """Estimated relative distance of the last period mean from its limit (module docstring);
    ``swing``: half the last period's peak-to-peak range. inf until two means are known."""
    if len(means) < 2:
        return math.inf
    d1 = means[-1] - means[-2]
    r = 0.0
    if len(means) >= 3 and means[-2] != means[-3]:
        r = min(max(d1 / (means[-2] - means[-3]), 0.0), 0.95)
    scale = max(abs(means[-1]), swing, 1e-300)
    return abs(d1) / (1.0 - r) / scale


@dataclass(frozen=True)
class Verdict:
    """The judge's answer after the last period.

    ``done``: judging may stop (steady, or stationary); ``converged``: within the tolerance;
    ``residual``: the Aitken residual, or the window mean's relative standard error when judged
    statistically; ``window``: the periods the result is to be averaged over (1, or the statistical
    window's length);
    ``noise``: why a stationary run cannot converge (None otherwise).
    """

    done: bool
    converged: bool
    residual: float
    window: int = 1
    noise: str | None = None


class SteadyJudge:
    """Period-by-period judgement of one approach to steady state (module docstring)."""

    def __init__(self, tolerance: float):
        self.tolerance = tolerance
        self.means: list[float] = []
        self.residual = math.inf  # the Aitken residual after the last period
        self.calm = 0  # consecutive settled periods with the residual below the tolerance
        self.start: int | None = None  # the statistical window's first period (None: not open)

    def add_period(self, values: np.ndarray, settled: bool = True) -> None:
        """Judge one more period from its samples of the judged quantity."""
        self.add_mean(float(values.mean()), 0.5 * float(values.max() - values.min()), settled)

    def add_mean(self, mean: float, swing: float, settled: bool = True) -> None:
        """Judge one more period from its mean and half its peak-to-peak range."""
        self.means.append(mean)
        self.residual = steady_residual(self.means, swing)
        self.calm = self.calm + 1 if self.residual < self.tolerance and settled else 0
        n, w = len(self.means), NOISE_WINDOW
        if n < 2 * w:
            return
        if self.start is not None and _drifts(self.means[self.start :]):
            self.start = None
        if self.start is None and not _drifts(self.means[-w:]):
            self.start = n - w

    @property
    def steady(self) -> bool:
        """The residual criterion: MIN_PERIODS judged, STEADY_PERIODS calm ones in a row."""
        return len(self.means) >= MIN_PERIODS and self.calm >= STEADY_PERIODS

    def verdict(self) -> Verdict:
        """Where the judgement stands (a query: it changes nothing)."""
        if self.steady:
            return Verdict(True, True, self.residual)
        if self.start is None:
            return Verdict(False, False, self.residual)
        y = np.asarray(self.means[self.start :])
        n = y.size
        mean, se, rho = _window_statistics(y)
        if se <= self.tolerance:
            return Verdict(True, True, se, n)
        needed = n * (se / self.tolerance) ** 2
        if needed <= NOISE_MAX_WINDOW and n < NOISE_MAX_WINDOW:
            return Verdict(False, False, se, n)  # grow the window
        noise = (
            f"stationary but noisy: the mean of the last {n} periods, {mean:.4g}, has a standard "
            f"error of {se:.2%} > tolerance {self.tolerance:g} (no significant drift; lag-one "
            f"autocorrelation {rho:.2f}; within the tolerance after about {needed:.0f} periods, "
            f"beyond the bound of {NOISE_MAX_WINDOW})"
        )
        return Verdict(True, False, se, n, noise)


def _drifts(means: list[float]) -> bool:
    """Whether the means show a significant linear trend (|slope| >= 2 standard errors)."""
    y = np.asarray(means)
    x = np.arange(y.size, dtype=float)
    slope, icpt = np.polyfit(x, y, 1)
    resid = y - (slope * x + icpt)
    se_slope = math.sqrt(float(resid @ resid) / (y.size - 2) / float(((x - x.mean()) ** 2).sum()))
    return bool(abs(slope) >= 2 * se_slope)


def _window_statistics(y: np.ndarray) -> tuple[float, float, float]:
    """(mean, relative standard error, lag-one autocorrelation) of a window of period means, the
    error that of an AR(1) series (module docstring)."""
    mean = float(y.mean())
    r = y - mean
    ss = float(r @ r)
    r1 = float(r[:-1] @ r[1:]) / ss if ss > 0.0 else 0.0
    rho = min(max(r1 + (1.0 + 4.0 * r1) / y.size, 0.0), RHO_MAX)
    se = float(y.std(ddof=1)) / math.sqrt(y.size) * math.sqrt((1.0 + rho) / (1.0 - rho))
    return mean, se / max(abs(mean), 1e-300), rho
