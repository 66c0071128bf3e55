"""Numerical robustness at the bounds of the schema: extreme but valid specs either converge or end
with ``converged: false`` and a reason, within bounded time; none hangs, raises or leaks NaN/inf.

Pass condition, for every case: :func:`steady.run` returns (no exception, no hang: a SIGALRM
guard fails the test after GUARD_S seconds) within ``numerics.max_periods`` periods, and either

- ``converged`` is true with a finite U (and a finite St wherever U > 0), or
- ``converged`` is false and ``failure`` is a non-empty string saying why;

and the result is strict JSON (``json.dumps(result, allow_nan=False)``: every number finite or
None), with the progress callback (which the service's worker uses for its time limit and for
cancellation) called once per period with a monotone, finite fraction in [0, 1).

The cases (L = 1 m, rho = 1000 kg/m3, f = 1 Hz, so A* = amplitude and M/(rho L^2) = mass / 1000;
Sw = 2 pi f A L / nu with A the tail amplitude, set through the viscosity):

- A* = 0.3, and A* just below the spine-slope limit of fmu/schema.py (|dy/ds| < MAX_SLOPE = 0.99
  at the tail; for the default wave, lambda = L and eps = 0.25, that is amplitude < 0.3126 m, so
  A* = 0.3 has slope 0.950 and is valid);
- C_P = 0.1 (the top of the paper's pressure-drag range);
- alpha = 16 (the top of the paper's skin-friction range) at the default viscosity, Sw ~ 1e6;
- Sw = 1e1 and Sw = 1e8 with Blasius friction (alpha = 1: without friction St does not depend on
  the viscosity at all), and Sw = 1e1 with alpha = 16 (the body barely moves);
- M/(rho L^2) = 0.01 (the accelerated start's own axial mass, so no fast phase);
- combinations: A* 0.3 with M/(rho L^2) 0.01 and alpha 16 at Sw 1e1 (with and without C_P 0.1),
  and A* 0.3 with M/(rho L^2) 0.01, C_P 0.1 at Sw 1e8;
- towed at A* 0.3: C_P 0.1 at 1 m/s, 1000 m/s (the speed bound) and 0 m/s (at Sw 1e1, alpha 16).

Coarse numerics (10 panels, 20 steps per period, at most MAX_PERIODS periods) keep each case to a
few seconds at most. The outcome observed for each case (coarse numerics, model 0.3.2, an AMD EPYC
without AVX-512) is noted beside it: it is documentation, not asserted, since either outcome passes.

Finally two or three of the specs go through :func:`sweep.run_case`, the JSON-in, result-out
entry point a sweep's Dask worker calls (the service's ``run_case_task`` wraps the same
:func:`flexswim.fmu.model.steady.run`): it must return the same result and never raise.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal

import pytest
from flexswim.fmu.model.results import CaseResult
from flexswim.fmu.model.schema import MAX_SLOPE, Spec
from flexswim.fmu.model.steady import run
from flexswim.fmu.studies.sweep import run_case

MAX_PERIODS = 100
NUMERICS = {"panels": 10, "steps_per_period": 20, "max_periods": MAX_PERIODS}
GUARD_S = 60  # a case takes at most ~3 s here: anything near this is a hang


def nu_for(sw: float, amplitude: float = 0.2, length: float = 1.0, frequency: float = 1.0) -> float:
    """The kinematic viscosity giving Sw = 2 pi f A L / nu."""
    return 2.0 * math.pi * frequency * amplitude * length / sw


def slope_per_amplitude(length=1.0, wavelength=1.0, epsilon=0.25) -> float:
    """Tail slope |dy/ds| per metre of amplitude of the wave (the expression of Spec's check)."""
    return 0.5 / (1 + epsilon) * math.hypot(1 / length, (1 + epsilon) * 2 * math.pi / wavelength)


A_EDGE = 0.999 * MAX_SLOPE / slope_per_amplitude()  # 0.31229 m: just inside the slope limit

# (id, spec sections other than numerics). Observed outcomes: converged or the failure, periods, St.
CASES = [
    # converged, 19 periods, St 0.427
    ("a_star_0.3", {"gait": {"amplitude": 0.3}}),
    # converged, 20 periods, St 0.476
    ("a_star_slope_edge", {"gait": {"amplitude": A_EDGE}}),
    # converged, 29 periods, St 0.438
    ("cp_0.1", {"drag": {"cp": 0.1}}),
    # converged, 19 periods, St 0.298 (Sw 1.26e6)
    ("alpha_16", {"drag": {"alpha": 16.0}}),
    # converged, 45 periods, St 1.232
    ("sw_1e1", {"drag": {"alpha": 1.0}, "fluid": {"viscosity": nu_for(1e1)}}),
    # unconverged, 39 periods: the coupling did not converge (velocity change nan); run again at T/40,
    # which failed too (non-finite flow solution); St None
    ("sw_1e1_alpha_16", {"drag": {"alpha": 16.0}, "fluid": {"viscosity": nu_for(1e1)}}),
    # converged, 16 periods, St 0.225
    ("sw_1e8", {"drag": {"alpha": 1.0}, "fluid": {"viscosity": nu_for(1e8)}}),
    # converged, 16 periods, St 0.219
    ("mass_ratio_0.01", {"body": {"mass": 10.0}}),
    # unconverged, 34 periods: the coupling did not converge; run again at T/40, which failed too; St 4.67
    (
        "a0.3_m0.01_alpha16_sw1e1",
        {
            "gait": {"amplitude": 0.3},
            "body": {"mass": 10.0},
            "drag": {"alpha": 16.0},
            "fluid": {"viscosity": nu_for(1e1, 0.3)},
        },
    ),
    # unconverged, 45 periods: "stationary but noisy: ... 0.03633, has a standard error of 0.24% >
    # tolerance 0.001 (no significant drift; ... within the tolerance after about 112 periods, beyond
    # the bound of 60)"; St 8.26
    (
        "a0.3_m0.01_cp0.1_alpha16_sw1e1",
        {
            "gait": {"amplitude": 0.3},
            "body": {"mass": 10.0},
            "drag": {"cp": 0.1, "alpha": 16.0},
            "fluid": {"viscosity": nu_for(1e1, 0.3)},
        },
    ),
    # converged, 25 periods, St 0.587
    (
        "a0.3_m0.01_cp0.1_sw1e8",
        {
            "gait": {"amplitude": 0.3},
            "body": {"mass": 10.0},
            "drag": {"cp": 0.1, "alpha": 1.0},
            "fluid": {"viscosity": nu_for(1e8, 0.3)},
        },
    ),
    # converged, 17 periods, St 0.3 (= f A / U by construction)
    ("towed_a0.3_cp0.1", {"gait": {"amplitude": 0.3}, "drag": {"cp": 0.1}, "motion": {"type": "towed"}}),
    # converged, 5 periods, St 3e-4 (thrust coefficient -0.14: reduced frequency ~ 0)
    (
        "towed_speed_1000",
        {"gait": {"amplitude": 0.3}, "drag": {"cp": 0.1}, "motion": {"type": "towed", "speed": 1000.0}},
    ),
    # unconverged, 40 periods: "stationary but noisy: the mean thrust [N/m] over the last 20 periods,
    # 24.43, has a standard error of 10.57% > tolerance 0.001 (...)"; St None (U = 0)
    (
        "towed_speed_0_alpha16_sw1e1",
        {
            "gait": {"amplitude": 0.3},
            "drag": {"cp": 0.1, "alpha": 16.0},
            "fluid": {"viscosity": nu_for(1e1, 0.3)},
            "motion": {"type": "towed", "speed": 0.0},
        },
    ),
]


class Hang(BaseException):
    """Raised by the alarm; a BaseException so that no ``except Exception`` swallows it."""


@contextlib.contextmanager
def guard(seconds: float):
    def ring(signum, frame):
        raise Hang(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def spec_of(sections: dict) -> Spec:
    return Spec.model_validate({**sections, "numerics": NUMERICS})


def check_result(result: CaseResult, spec: Spec) -> None:
    """The pass condition of the module docstring (the progress check aside)."""
    json.dumps(result.document(), allow_nan=False)  # ValueError on any NaN or inf
    assert 1 <= result.periods <= spec.numerics.max_periods
    if result.converged:
        assert result.failure is None
        assert math.isfinite(result.U)
        if result.U > 0:
            assert math.isfinite(result.St) and result.St > 0
        else:
            assert result.St is None
        assert result.residual is not None and math.isfinite(result.residual)
    else:
        assert isinstance(result.failure, str) and result.failure.strip(), result


def test_the_amplitude_cases_are_inside_the_slope_limit():
    """A* = 0.3 is valid (slope 0.950 < 0.99); the edge case is valid and just past it is not."""
    per_amp = slope_per_amplitude()
    assert 0.3 * per_amp < MAX_SLOPE
    spec_of({"gait": {"amplitude": 0.3}})
    spec_of({"gait": {"amplitude": A_EDGE}})
    with pytest.raises(ValueError, match="slope"):
        spec_of({"gait": {"amplitude": 1.002 * MAX_SLOPE / per_amp}})


@pytest.mark.slow
@pytest.mark.parametrize("sections", [c[1] for c in CASES], ids=[c[0] for c in CASES])
def test_extreme_spec_converges_or_fails_with_a_reason(sections):
    spec = spec_of(sections)
    told: list[tuple[float, str]] = []
    with guard(GUARD_S):
        result = run(spec, progress=lambda fraction, message: told.append((fraction, message)))
    check_result(result, spec)
    # Sw and A* as intended (Sw through the viscosity, A the tail amplitude).
    A = spec.gait.amplitude
    assert result.A_star == pytest.approx(A)
    assert result.Sw == pytest.approx(2 * math.pi * A / spec.fluid.viscosity)
    # The worker's time limit and cancellation act in the progress callback: once per period, of the
    # first run and of its repetition at a finer step after a breakdown (steady.run), whose messages
    # say so; the result is the repetition's unless that broke down too.
    calls = [fraction for fraction, _ in told]
    again = [m for _, m in told if m.startswith("again at steps_per_period")]
    if not hasattr(result, "refinement"):
        assert not again and len(calls) == result.periods
    elif result.spec["numerics"]["steps_per_period"] > spec.numerics.steps_per_period:
        assert len(again) == result.periods
    else:  # both broke down: the first run's result
        assert "failed too" in result.refinement and len(calls) - len(again) == result.periods
    assert all(math.isfinite(c) and 0.0 <= c < 1.0 for c in calls)
    assert calls == sorted(calls)


WORKER_CASES = ["sw_1e1_alpha_16", "a0.3_m0.01_alpha16_sw1e1", "towed_speed_0_alpha16_sw1e1"]


@pytest.mark.slow
@pytest.mark.parametrize("name", WORKER_CASES)
def test_the_worker_entry_point_returns_the_same_result(name):
    """sweep.run_case (spec JSON in, result out, what a sweep's worker runs) never raises and
    gives what run() gives (the solver is deterministic), unconverged cases included."""
    spec = spec_of(dict(CASES)[name])
    with guard(GUARD_S):
        via_worker = run_case(spec.canonical_json())
        direct = run(spec)
    check_result(via_worker, spec)
    for key in ("converged", "failure", "periods", "St", "U", "residual"):
        assert getattr(via_worker, key) == getattr(direct, key), key
