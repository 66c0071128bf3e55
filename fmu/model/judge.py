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

A run whose period means fluctuate without drift is judged statistically instead: over the last
NOISE_WINDOW periods no significant linear trend (|slope| < 2 standard errors); the mean over that
window then estimates the steady mean with the standard error std / sqrt(window). Within the
tolerance (relative) it counts as converged, its result averaged over the window; above it the run
cannot converge, and the verdict says why (e.g. a body that barely moves, whose mean speed is a small
difference of wake-driven fluctuations). That needs 2 x NOISE_WINDOW periods of judgement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

STEADY_PERIODS = 3
MIN_PERIODS = 5
NOISE_WINDOW = 20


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
    statistically; ``window``: the periods the result is to be averaged over (1, or NOISE_WINDOW);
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

    def add_period(self, values: np.ndarray, settled: bool = True) -> None:
        """Judge one more period from its samples of the judged quantity."""
        self.add_mean(float(values.mean()), 0.5 * float(values.max() - values.min()), settled)

    def add_mean(self, mean: float, swing: float, settled: bool = True) -> None:
        """Judge one more period from its mean and half its peak-to-peak range."""
        self.means.append(mean)
        self.residual = steady_residual(self.means, swing)
        self.calm = self.calm + 1 if self.residual < self.tolerance and settled else 0

    @property
    def steady(self) -> bool:
        """The residual criterion: MIN_PERIODS judged, STEADY_PERIODS calm ones in a row."""
        return len(self.means) >= MIN_PERIODS and self.calm >= STEADY_PERIODS

    def verdict(self) -> Verdict:
        """Where the judgement stands (a query: it changes nothing)."""
        if self.steady:
            return Verdict(True, True, self.residual)
        stationary = self._stationary_window()
        if stationary is None:
            return Verdict(False, False, self.residual)
        mean, se_mean = stationary
        if se_mean <= self.tolerance:
            return Verdict(True, True, se_mean, NOISE_WINDOW)
        noise = (
            f"stationary but noisy: the mean of the last {NOISE_WINDOW} periods, {mean:.4g}, has a standard "
            f"error of {se_mean:.2%} > tolerance {self.tolerance:g} (no significant drift)"
        )
        return Verdict(True, False, se_mean, NOISE_WINDOW, noise)

    def _stationary_window(self) -> tuple[float, float] | None:
        """(mean, relative standard error) of the last NOISE_WINDOW means if they show no significant
        linear trend and 2 x NOISE_WINDOW periods were judged; None otherwise."""
        w = NOISE_WINDOW
        if len(self.means) < 2 * w:
            return None
        y = np.asarray(self.means[-w:])
        x = np.arange(w, dtype=float)
        slope, icpt = np.polyfit(x, y, 1)
        resid = y - (slope * x + icpt)
        se_slope = math.sqrt(float(resid @ resid) / (w - 2) / float(((x - x.mean()) ** 2).sum()))
        if abs(slope) >= 2 * se_slope:
            return None
        scale = max(abs(float(y.mean())), 1e-300)
        return float(y.mean()), float(y.std(ddof=1)) / math.sqrt(w) / scale
