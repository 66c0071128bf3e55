"""The FMU's power outputs (issue 25): ``power``, ``power_mean``, ``power_coefficient``,
``cost_of_transport`` and ``froude_efficiency`` (swimmer_core's docstring, "Power").

FMI 2.0 and 3.0, each FMU built once per test process, driven through test_fmu's ``Slave``. The reference
is the model's Simulation of the same spec stepped at the same communication points (its ``power``
record), and the model's one definition of the derived fields, ``results.power_fields``. Small
numerics (10 panels, 20 steps per period, dt = 0.05 s at 1 Hz), a few periods: about a second each.
"""

from __future__ import annotations

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from flexswim.fmu.model.results import power_fields  # noqa: E402
from flexswim.fmu.model.schema import Body, Spec  # noqa: E402
from flexswim.fmu.model.simulation import Simulation  # noqa: E402
from test_fmu import SMALL, Slave  # noqa: E402  (same folder, on sys.path under pytest)

POWER = ["power", "power_mean", "power_coefficient", "cost_of_transport", "froude_efficiency"]
READ = ["U_mean", "thrust_mean", *POWER]
DERIVED = ("power_coefficient", "cost_of_transport", "froude_efficiency")
N = SMALL["steps_per_period"]  # the default frequency, 1 Hz: dt = 1 / N s


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def fmu(request, built_fmus):  # conftest.py
    return built_fmus(request.param)


def spec_of(motion: dict) -> Spec:
    return Spec.model_validate({"motion": motion, "numerics": SMALL})


def expected(spec: Spec, out: dict[str, float]) -> dict[str, float]:
    """power_fields of the FMU's own U_mean, thrust_mean and power_mean, 0 where it gives none."""
    fields = power_fields(spec, out["U_mean"], out["thrust_mean"], out["power_mean"])
    return {name: 0.0 if fields.get(name) is None else fields[name] for name in DERIVED}


def run(path, values: dict, spec: Spec, steps: int, h: float):
    """The FMU and the Simulation of ``spec`` stepped to the same ``steps`` communication points
    h apart; yields (FMU outputs, Simulation records, t) at each."""
    slave = Slave(path, values).init()
    sim = Simulation(spec, frequency_ramp_periods=1.0)
    try:
        out = dict(zip(READ, slave.get(READ), strict=True))
        assert all(out[name] == 0.0 for name in POWER), out  # before the first step
        t = 0.0
        for _ in range(steps):
            assert slave.step(h) == 0
            t += h
            while sim.t < t - 1e-9 * sim.dt:
                sim.step()
            yield dict(zip(READ, slave.get(READ), strict=True)), sim.records(), t
    finally:
        slave.close()


def test_a_towed_runs_power_mean_is_the_mean_of_the_models_power_record(fmu):
    """Communication step = the solver's dt, so each communication point is a step of the record:
    ``power`` is the record's sample bit for bit, and ``power_mean`` at the end of the 4th period is
    the trapezoidal mean of the record over the last period's steps (thrust_mean's rule), i.e. the
    library's mean of those N steps (steady.run's) plus the end correction (p_0 - p_N) / 2N."""
    spec = spec_of({"type": "towed", "speed": 0.5})  # below the wave's speed f lambda = 1 m/s
    values = {"motion": "towed", "towed_speed": 0.5}
    for out, rec, t in run(fmu, values, spec, 4 * N, 1.0 / N):
        assert out["power"] == rec["power"][-1] and rec["t"][-1] == pytest.approx(t, abs=1e-12)
        assert out == pytest.approx({**out, **expected(spec, out)}, rel=1e-12, abs=1e-300)
    assert len(rec["t"]) == 4 * N + 1
    p = rec["power"][3 * N :]  # the last period: N + 1 samples, both ends included
    library_mean = float(np.mean(p[1:]))  # as steady.run's result averages the period's N steps
    assert out["power_mean"] == pytest.approx(library_mean + (p[0] - p[-1]) / (2 * N), rel=1e-12)
    assert abs(out["power_mean"] - library_mean) <= abs(p[0] - p[-1]) / (2 * N) + 1e-12
    # Towed slower than its wave, the body spends power and makes thrust; the derived fields are
    # the definitions' (docs/MODEL.md), and the Froude efficiency a share of the power.
    U, T, P = out["U_mean"], out["thrust_mean"], out["power_mean"]
    assert U == pytest.approx(0.5, rel=1e-12) and P > 1.0 and T > 1.0
    assert out["power_coefficient"] == pytest.approx(P / (0.5 * 1000.0 * U**3 * 1.0), rel=1e-12)
    assert out["cost_of_transport"] == pytest.approx(P / (Body().mass * U), rel=1e-12)
    assert out["froude_efficiency"] == pytest.approx(U * T / P, rel=1e-12)
    assert 0.0 < out["froude_efficiency"] < 1.0


def test_a_towed_body_driven_by_the_flow_has_froude_efficiency_0(fmu):
    """Towed faster than its wave (1.5 m/s > f lambda), the mean power is negative: power_fields
    gives no Froude efficiency (the output is 0), the coefficient and the cost are negative."""
    spec = spec_of({"type": "towed", "speed": 1.5})
    values = {"motion": "towed", "towed_speed": 1.5}
    for out, rec, _t in run(fmu, values, spec, 2 * N, 1.0 / N):
        assert out == pytest.approx({**out, **expected(spec, out)}, rel=1e-12, abs=1e-300)
        assert out["power"] == rec["power"][-1]
    assert out["power_mean"] < 0.0 and out["froude_efficiency"] == 0.0
    assert out["power_coefficient"] < 0.0 and out["cost_of_transport"] < 0.0


def test_free_mode_gives_froude_efficiency_0(fmu):
    """A free swimmer from rest, communication step 2 dt: no Froude efficiency at any point; the
    coefficient and the cost of transport are power_fields' of the FMU's own means (0 while
    U_mean <= 0, where they are undefined), and the instantaneous power is the record's."""
    spec = spec_of({"type": "free"})
    for out, rec, t in run(fmu, {}, spec, 3 * N // 2, 2.0 / N):
        assert out["froude_efficiency"] == 0.0
        assert out == pytest.approx({**out, **expected(spec, out)}, rel=1e-12, abs=1e-300)
        assert out["power"] == rec["power"][-1] and rec["t"][-1] == pytest.approx(t, abs=1e-12)
    U, P = out["U_mean"], out["power_mean"]
    assert U > 0.1 and P != 0.0  # after 3 periods: both defined, so the test compares real values
    assert out["power_coefficient"] == pytest.approx(P / (0.5 * 1000.0 * U**3 * 1.0), rel=1e-12)
    assert out["cost_of_transport"] == pytest.approx(P / (Body().mass * U), rel=1e-12) != 0.0
