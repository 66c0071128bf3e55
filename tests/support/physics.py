"""Small, fast set-ups of the model for the physics tests (towed plates, period records, harmonics)."""

from __future__ import annotations

import math

import numpy as np
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.simulation import Simulation

RHO = 1000.0


def observed_order(f1: float, f2: float, f3: float) -> float:
    """The order of convergence of three values at successively halved steps (h, h/2, h/4): log2 of
    the ratio of their successive differences."""
    return math.log2(abs((f1 - f2) / (f2 - f3)))


def plate_spec(k, heave=0.01, pitch=0.0, phase=90.0, pivot=0.25, panels=40, spp=80, **numerics):
    """A towed flat plate (chord 1 m, U = 1 m/s) oscillating at reduced frequency k = omega b / U."""
    f = k / math.pi
    num = dict(panels=panels, steps_per_period=spp, wake_cutoff=1000.0, vortex_core=0.002)
    num.update(numerics)
    return Spec.model_validate(
        dict(
            gait=dict(type="heave_pitch", heave=heave, pitch=pitch, phase=phase, pivot=pivot, frequency=f),
            body=dict(length=1.0),
            motion=dict(type="towed", speed=1.0),
            numerics=num,
        )
    )


def run_periods(spec: Spec, periods: int) -> Simulation:
    sim = Simulation(spec)
    for _ in range(periods * spec.numerics.steps_per_period):
        sim.step()
    return sim


def assert_kelvin_every_step(spec: Spec, periods: int = 12) -> None:
    """Run ``spec`` for ``periods`` periods: bound + wake circulation is 0 to 1e-12 of the largest bound
    circulation at every step (a towed swimmer's wake must have reached its freeze by then)."""
    sim = run_periods(spec, periods)
    r = sim.records()
    assert sim.flow.wake.first_active > 0 or spec.gait.type == "heave_pitch"
    scale = np.abs(r["bound_circulation"]).max()
    assert scale > 0
    assert np.abs(r["total_circulation"]).max() <= 1e-12 * scale


def last_period(sim: Simulation, name: str) -> tuple[np.ndarray, np.ndarray]:
    n = sim.spec.numerics.steps_per_period
    r = sim.records()
    return r["t"][-n:], r[name][-n:]


def harmonic(sim: Simulation, name: str) -> complex:
    """Complex amplitude X of the last period of a record, x(t) = Im(X exp(i omega t))."""
    t, f = last_period(sim, name)
    w = 2 * math.pi * sim.spec.gait.frequency
    return complex(2j * np.mean(f * np.exp(-1j * w * t)))


def freeze_case(cutoff: float, periods: int = 12) -> Simulation:
    """The far-wake freeze case: a towed plate heaving at k = 2, h0 = 0.01 m, 20 panels, T/40, default
    core, suction on, run for ``periods`` (its first vortices pass 10 L at period 7-8)."""
    spec = plate_spec(
        2.0, heave=0.01, panels=20, spp=40, vortex_core=0.02, wake_cutoff=cutoff, leading_edge_suction=True
    )
    return run_periods(spec, periods)
