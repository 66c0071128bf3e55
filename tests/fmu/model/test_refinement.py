"""steady.run runs a case whose flow solution became non-finite, or whose coupling of the flow and
Newton's law did not converge, again once, at twice the steps per period, and says so in the result
(the extra field ``refinement``); other failures are not repeated.

The breakdown is a stand-in (Simulation.step raising SimulationFailed at the coarse step only), so that
the runner's logic is tested without the slow laminar case that motivated it (steady.py's
REFINE_FACTOR comment: the measured cases)."""

from __future__ import annotations

import flexswim.fmu.model.simulation as simulation
import pytest
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import run

COARSE = 16


def spec(steps: int = COARSE, max_periods: int = 4) -> Spec:
    numerics = {"panels": 8, "steps_per_period": steps, "max_periods": max_periods, "tolerance": 1e-2}
    return Spec.model_validate({"drag": {"cp": 0.01}, "numerics": numerics})


def breaking(monkeypatch, at_steps: tuple[int, ...], message: str) -> list[int]:
    """Make Simulation.step raise SimulationFailed(message) at its 20th step for the steps per period
    in ``at_steps``; returns the steps per period of every Simulation that stepped."""
    step, seen = simulation.Simulation.step, []

    def maybe_fail(sim, dt=None):
        n = sim.spec.numerics.steps_per_period
        if sim.steps == 0:
            seen.append(n)
        if n in at_steps and sim.steps == 20:
            raise simulation.SimulationFailed(message)
        step(sim, dt)

    monkeypatch.setattr(simulation.Simulation, "step", maybe_fail)
    return seen


BREAKDOWNS = {
    "non-finite": "non-finite flow solution at t = 1 s (step 20)",
    "coupling": "the coupling of the flow and Newton's law did not converge at t = 1 s (velocity change",
}


@pytest.mark.parametrize("kind", BREAKDOWNS)
def test_a_breakdown_is_run_again_at_twice_the_steps_and_the_result_says_so(monkeypatch, kind):
    seen = breaking(monkeypatch, (COARSE,), BREAKDOWNS[kind])
    told: list[tuple[float, str]] = []
    r = run(spec(), progress=lambda f, m: told.append((f, m)))
    assert seen == [COARSE, 2 * COARSE]
    assert r.failure is None or BREAKDOWNS[kind] not in r.failure  # the finer run's own verdict
    assert r.spec["numerics"]["steps_per_period"] == 2 * COARSE
    assert r.refinement == f"{BREAKDOWNS[kind]}; run again at steps_per_period = {2 * COARSE}"
    assert r.model_dump()["refinement"] == r.refinement  # in the result's document
    fractions = [f for f, _ in told]
    assert fractions == sorted(fractions) and max(fractions) <= 0.99
    assert told[-1][1].startswith(f"again at steps_per_period = {2 * COARSE}: ")
    # The same case without the breakdown: no field, its own steps.
    monkeypatch.undo()
    plain = run(spec())
    assert not hasattr(plain, "refinement") and plain.spec["numerics"]["steps_per_period"] == COARSE


def test_when_the_finer_run_fails_too_the_first_result_is_kept_with_both_failures(monkeypatch):
    seen = breaking(monkeypatch, (COARSE, 2 * COARSE), "non-finite flow solution at step 20")
    r = run(spec())
    assert seen == [COARSE, 2 * COARSE]
    assert r.converged is False and r.spec["numerics"]["steps_per_period"] == COARSE
    assert r.failure == "non-finite flow solution at step 20"
    assert r.refinement == (
        f"non-finite flow solution at step 20; run again at steps_per_period = {2 * COARSE}, which "
        "failed too: non-finite flow solution at step 20"
    )


@pytest.mark.parametrize("kind", ["not steady", "interrupted", "bound"])
def test_other_failures_and_the_finest_step_are_not_run_again(monkeypatch, kind):
    if kind == "not steady":  # max_periods reached: not a breakdown
        seen = breaking(monkeypatch, (), "")
        r = run(spec(max_periods=1))
        assert "not steady after 1 periods" in r.failure
    elif kind == "interrupted":
        seen = breaking(monkeypatch, (), "")
        asked = iter(range(10**6))
        r = run(spec(), stop=lambda: next(asked) >= 25)  # Ctrl-C after 25 steps
        assert r.interrupted is True
    else:  # 2000 steps a period is the schema's bound: nothing finer to try
        seen = breaking(monkeypatch, (2000,), "non-finite flow solution")
        r = run(spec(steps=2000, max_periods=1))
        assert r.failure == "non-finite flow solution"
    assert len(seen) == 1 and not hasattr(r, "refinement")
