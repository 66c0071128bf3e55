"""The steady runner's progress estimate (flexswim.fmu.model.progress): it tracks the work instead
of sitting at 99 % from the second period on, as the runner's former residual-based fraction did."""

from __future__ import annotations

import math

from flexswim.fmu.model.progress import WorkEstimate
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import FAST_TOLERANCE, run


def test_progress_tracks_the_work_instead_of_sticking_at_99_percent():
    # The residuals of a small-amplitude run (A* = 0.02, 10 panels, T/16): a spuriously small
    # residual in period 2, then a slow geometric approach in the fast start, 37 periods, and the
    # true-mass phase, 5 more. The former fraction was 0.99 from period 2 on.
    periods = [(1, True, math.inf), (2, True, 3.6e-3)]
    periods += [(k, True, 5.8e-2 * 0.95 ** (k - 3)) for k in range(3, 38)]
    periods += [(38, False, math.inf), (39, False, 4.6e-5)] + [(k, False, 9e-4) for k in (40, 41, 42)]
    estimate = WorkEstimate(Spec.model_validate({"gait": {"amplitude": 0.02}}), FAST_TOLERANCE * 1e-3)
    shown = [estimate.update(k, fast, r) for k, fast, r in periods]
    assert shown == sorted(shown) and max(shown) <= 0.99
    assert shown[1] < 0.25 and shown[9] < 0.5  # periods 2 and 10 of 42
    assert 0.5 < shown[25] < 0.9 and shown[-1] > 0.9  # period 26; the last


def test_progress_never_goes_back_and_survives_an_undefined_residual():
    estimate = WorkEstimate(Spec(), FAST_TOLERANCE * 1e-3)
    first = estimate.update(1, False, math.inf)
    assert 0 < first < 0.99
    assert estimate.update(2, False, math.nan) >= first
    assert not math.isnan(estimate.fraction)


def test_the_runner_reports_the_estimate_and_its_end():
    """A short towed run (a steady state is reached): the fractions rise, stay below 1, and the
    messages name the period and residual."""
    spec = Spec.model_validate(
        {"motion": {"type": "towed", "speed": 0.5}, "numerics": {"panels": 6, "steps_per_period": 10}}
    )
    seen = []
    result = run(spec, progress=lambda f, m: seen.append((f, m)))
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and 0 < fractions[0] and fractions[-1] <= 0.99
    assert len(seen) == result.periods and seen[-1][1].startswith(f"period {result.periods}: residual")
    assert fractions[0] < 0.5  # the first of several periods is not reported as nearly done
