"""The statistical route of the steady-state judge (fmu/model/judge.py): a window of period means that
opens once they show no drift, grows until its mean is known within the tolerance or a mean within it
is out of reach of the bound NOISE_MAX_WINDOW, and an AR(1) standard error.

The period means are synthetic, so that what each test asks is known exactly: white or AR(1) noise
about a mean of 1 (seeded), with the tolerance set against the noise's standard deviation. The Aitken
residual of such noise never stays below the tolerance, so only the statistical route can end them.
"""

from __future__ import annotations

import math

import numpy as np
from flexswim.fmu.model import judge
from flexswim.fmu.model.judge import NOISE_MAX_WINDOW, NOISE_WINDOW, SteadyJudge

TOL = 0.005


def feed(means) -> tuple[SteadyJudge, list[judge.Verdict]]:
    """A judge fed ``means`` one by one (a swing of 0.1: an oscillating run), until it is done."""
    j, seen = SteadyJudge(TOL), []
    for m in means:
        j.add_mean(float(m), 0.1)
        seen.append(j.verdict())
        if seen[-1].done:
            break
    return j, seen


def white(sigma: float, n: int = 400, seed: int = 0) -> np.ndarray:
    return 1.0 + sigma * np.random.default_rng(seed).standard_normal(n)


def test_a_quiet_window_converges_once_2_x_noise_window_periods_were_judged():
    # sigma = 1 %: a window of 20 has a standard error of about 0.22 %, within TOL.
    j, seen = feed(white(0.01))
    assert len(seen) == 2 * NOISE_WINDOW and not any(v.done for v in seen[:-1])
    v = seen[-1]
    assert v.done and v.converged and v.window == NOISE_WINDOW and v.noise is None
    assert 0 < v.residual <= TOL


def test_the_window_grows_until_its_mean_is_within_the_tolerance():
    # sigma = 3 %: at 20 periods the error is about 0.67 % > TOL; a window of ~36 reaches TOL, within
    # the bound of 60, so the judge goes on instead of giving up.
    j, seen = feed(white(0.03, seed=3))
    v = seen[-1]
    first = seen[2 * NOISE_WINDOW - 1]
    assert not first.done and first.residual > TOL and first.window == NOISE_WINDOW  # opened, growing
    assert v.done and v.converged and NOISE_WINDOW < v.window <= NOISE_MAX_WINDOW
    assert len(seen) == NOISE_WINDOW + v.window  # the window holds every period since it opened
    mean, se, _ = judge._window_statistics(np.asarray(j.means[-v.window :]))
    assert v.residual == se <= TOL


def test_a_mean_out_of_reach_of_the_bound_ends_at_once_and_says_how_long_it_would_take():
    # sigma = 10 %: about 2.2 % at 20 periods, a mean within TOL would take ~400 periods (> 60).
    j, seen = feed(white(0.10, seed=1))
    v = seen[-1]
    assert len(seen) == 2 * NOISE_WINDOW and v.done and not v.converged and v.window == NOISE_WINDOW
    needed = NOISE_WINDOW * (v.residual / TOL) ** 2
    assert needed > NOISE_MAX_WINDOW
    assert v.noise.startswith(f"stationary but noisy: the mean of the last {NOISE_WINDOW} periods")
    assert f"within the tolerance after about {needed:.0f} periods" in v.noise
    assert f"beyond the bound of {NOISE_MAX_WINDOW}" in v.noise


def test_the_window_never_grows_past_its_bound():
    # Quiet at first (the window opens and grows: about 0.7 % at 20 periods), then noisier, so that
    # the error stops falling: the run ends unconverged with at most NOISE_MAX_WINDOW periods averaged.
    means = np.concatenate((white(0.03, 40, seed=3), white(0.045, 400, seed=4)))
    j, seen = feed(means)
    v = seen[-1]
    assert v.done and not v.converged and v.window <= NOISE_MAX_WINDOW
    assert all(s.window <= NOISE_MAX_WINDOW for s in seen)


def test_a_drift_closes_the_window_and_it_opens_again_on_the_last_noise_window_periods():
    # 45 noisy periods (the window opens at 40 and grows), then a steady drift of 1 % a period for
    # 30 periods: the window closes once the drift is significant; flat again, it reopens on the last
    # 20 means and ends there. (Seed 6: with other seeds the drift's start can raise the growing
    # window's error first, and the run ends there as noisy: unconverged, which is also honest.)
    rng = np.random.default_rng(6)
    noise = 0.03 * rng.standard_normal(200)
    level = np.concatenate((np.zeros(45), 0.01 * np.arange(1, 31), np.full(125, 0.30)))
    j, seen = feed(1.0 + level + noise)
    opened = seen[2 * NOISE_WINDOW - 1]
    assert opened.window == NOISE_WINDOW and not opened.done
    closed = [k for k, s in enumerate(seen) if k >= 2 * NOISE_WINDOW and s.window == 1]
    assert closed and 45 <= closed[0] < 75  # during the drift, the window is shut
    v = seen[-1]
    assert v.done and v.converged and v.window == NOISE_WINDOW and len(seen) - v.window > closed[0]
    assert abs(np.mean(j.means[-v.window :]) - 1.30) < 0.03  # the mean after the drift


def coverage(r: float, count: int = 2000, seed: int = 1) -> tuple[float, float]:
    """The share of ``count`` AR(1) series (lag-one autocorrelation r, unit innovations, mean 10)
    whose mean +- 1.96 se over a window of NOISE_WINDOW covers 10: se the judge's, and std / sqrt(n)."""
    rng = np.random.default_rng(seed)
    n = NOISE_WINDOW
    e = rng.standard_normal((count, 3 * n))
    x = np.empty_like(e)
    x[:, 0] = e[:, 0] / math.sqrt(1 - r * r)
    for t in range(1, x.shape[1]):
        x[:, t] = r * x[:, t - 1] + e[:, t]
    ours = naive = 0
    for y in 10.0 + x[:, -n:]:
        mean, se, _ = judge._window_statistics(y)
        ours += abs(mean - 10.0) < 1.96 * se * mean
        naive += abs(mean - 10.0) < 1.96 * y.std(ddof=1) / math.sqrt(n)
    return ours / count, naive / count


def test_the_ar1_error_covers_the_mean_of_correlated_period_means():
    """The judge's standard error against the truth, on AR(1) series of known mean. At r = 0.4 (the
    slowest laminar swimmers' lag-one autocorrelation, bench/laminar_noise.py) the 95 % interval of a
    window of 20 covers the mean in 0.91 of them (measured, seed 1: the bias-corrected lag-one
    estimate still falls short of 0.95 at n = 20), std / sqrt(n) alone in 0.77; on white noise in
    0.96 and 0.94 (binomial standard error 0.007 at 2000 series)."""
    ours, naive = coverage(0.4)
    assert ours >= 0.87 and naive <= 0.80
    ours, naive = coverage(0.0)
    assert ours >= 0.93 and naive >= 0.93
