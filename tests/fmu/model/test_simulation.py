"""The step interface: inputs changed between steps keep the body's motion continuous."""

import math

import numpy as np
import pytest
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.simulation import AMPLITUDE_RAMP_PERIODS, Simulation
from pydantic import ValidationError


def towed(**gait):
    return Simulation(Spec.model_validate({"gait": gait, "motion": {"type": "towed", "speed": 0.7}}))


def shapes(sim, steps):
    """Node positions relative to the reference point and node velocities, per step."""
    out = []
    for _ in range(steps):
        sim.step()
        body = sim.flow.body
        out.append((body.x - sim.position[0], body.y - sim.position[1], body.u - sim.velocity[0], body.v))
    return out


def test_frequency_change_keeps_the_shape_continuous():
    sim = towed()
    before = shapes(sim, 30)
    sim.set_inputs(frequency=2.0)
    after = shapes(sim, 5)
    step_before = np.abs(before[-1][1] - before[-2][1]).max()
    jump = np.abs(after[0][1] - before[-1][1]).max()
    assert jump < 2.5 * step_before  # twice the frequency moves twice as far, but never jumps
    assert sim.omega == pytest.approx(4 * math.pi)


def test_amplitude_ramp_is_continuous_and_its_rate_is_in_the_velocities():
    sim = towed(amplitude=0.1)
    shapes(sim, 20)
    sim.set_inputs(amplitude=0.2)
    ramp = shapes(sim, 41)  # one period = the ramp, and one step past it
    dt = sim.dt
    for (x0, y0, u0, v0), (x1, y1, u1, v1) in zip(ramp[:-1], ramp[1:], strict=True):
        # Trapezoidal check of d(shape)/dt = velocity: O(dt^2) with the ramp rate included (without
        # it the lateral error would be 5 %).
        assert np.abs((y1 - y0) / dt - 0.5 * (v0 + v1)).max() < 0.005 * np.abs(v1).max()
        assert np.abs((x1 - x0) / dt - 0.5 * (u0 + u1)).max() < 0.005 * np.abs(v1).max()
    a, rate = sim.amplitude_at(sim.t)
    assert a == 0.2 and rate == 0.0
    assert AMPLITUDE_RAMP_PERIODS == 1.0


def test_bad_inputs_are_refused_with_the_field_named():
    sim = towed()
    with pytest.raises(ValidationError, match="frequency"):
        sim.set_inputs(frequency=-1.0)
    with pytest.raises(ValidationError, match="A\\*"):
        sim.set_inputs(amplitude=0.9)
    with pytest.raises(KeyError, match="allowed"):
        sim.set_inputs(colour=1.0)
