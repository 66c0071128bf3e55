"""The FMU's heave/pitch gait (structural parameter ``gait = "heave_pitch"``, swimmer_core's GAITS).

A towed heaving and pitching plate run through fmpy, FMI 2.0 and 3.0 (each FMU built once per
test process), against the CLI's towed result for the same spec (``flexswim simulate --gait heave_pitch
... --towed-speed 1 --json --timeseries``): the same Simulation, stepped at the same dt, so with the
communication step equal to the solver's dt every output at every step is bit-identical to the CLI's
time series, and the period-mean thrust, the lift amplitude and St computed from the FMU's outputs
are the CLI's to rounding. Small numerics: 10 panels, 40 steps per period, 10 periods (the CLI's run
to steady state), about a second each.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from flexswim.fmu.fmi.swimmer_core import interpolate  # noqa: E402
from flexswim.fmu.model.schema import HeavePitchGait, Spec  # noqa: E402
from flexswim.fmu.model.simulation import Simulation  # noqa: E402
from flexswim.fmu.model.steady import first_harmonic  # noqa: E402
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from test_fmu import Slave  # noqa: E402  (same folder, on sys.path under pytest)

# The plate: chord 1 m, heave 0.02 m, pitch 5 deg leading heave by 90 deg about the quarter chord,
# 0.5 Hz, towed at 1 m/s; the pitch makes a mean thrust (without leading-edge suction a plate that
# only heaves has none). The CLI's run reaches steady state in 10 periods.
PLATE = {"heave": 0.02, "pitch": 5.0, "phase": 90.0, "pivot": 0.25, "frequency": 0.5}
TOWED = {"motion": "towed", "towed_speed": 1.0}
NUMERICS = {"panels": 10, "steps_per_period": 40}
CLI_ARGS = ["--gait", "heave_pitch", "--heave", "0.02", "--pitch", "5", "--phase", "90", "--pivot", "0.25"]
CLI_ARGS += ["--frequency", "0.5", "--towed-speed", "1", "--panels", "10", "--steps-per-period", "40"]
SERIES = ["thrust", "lateral_force", "U", "V", "x", "y", "drag"]


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def fmu(request, built_fmus):  # conftest.py
    return request.param, built_fmus(request.param)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """The CLI's towed run to steady state: its JSON result and its time series (one row per step)."""
    import contextlib
    import io

    from flexswim.clients.cli import main

    series = tmp_path_factory.mktemp("cli") / "plate.csv"
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(["simulate", *CLI_ARGS, "--json", "--timeseries", str(series)])
    assert code == 0  # converged
    names = series.read_text().splitlines()[1].split(",")
    table = np.loadtxt(series, delimiter=",", skiprows=2)
    return json.loads(out.getvalue()), {name: table[:, i] for i, name in enumerate(names)}


def test_the_model_description_declares_the_gait_and_the_plates_variables(fmu):
    from fmpy.validation import validate_fmu

    version, path = fmu
    assert validate_fmu(str(path)) == []
    var = {v.name: v for v in read_model_description(str(path)).modelVariables}
    assert var["gait"].type == "String" and var["gait"].start == "wave"
    assert (var["gait"].causality, var["gait"].variability) == ("parameter", "fixed")
    assert {"'wave'", "'heave_pitch'"} <= set(var["gait"].description.replace(",", " ").split())
    assert var["heave"].causality == "input" and var["heave"].variability == "continuous"
    assert var["heave"].unit == "m" and float(var["heave"].start) == HeavePitchGait().heave
    for name in ("pitch", "phase", "pivot"):
        assert (var[name].causality, var[name].variability) == ("parameter", "fixed"), name
        assert float(var[name].start) == getattr(HeavePitchGait(), name), name
    assert var["pitch"].unit == "deg" and var["phase"].unit == "deg"
    assert "(gait = 'heave_pitch' only)" in var["heave"].description
    assert "(gait = 'wave' only)" in var["amplitude"].description


def test_a_towed_plate_matches_the_clis_towed_run_step_by_step(fmu, cli_run):
    """Reference: the CLI's result and time series for the same spec. The communication step is the
    solver's dt (1/20 s), so each output is a solver sample itself (no interpolation): equal bit for
    bit. The period means are computed from the FMU's outputs as the CLI's result computes them from
    its samples (the last period's n samples), so they agree to rounding."""
    version, path = fmu
    result, series = cli_run
    periods, n, f = result["periods"], NUMERICS["steps_per_period"], PLATE["frequency"]
    r = simulate_fmu(
        str(path),
        stop_time=periods / f,
        output_interval=1.0 / (f * n),
        start_values={"gait": "heave_pitch", **PLATE, **TOWED, **NUMERICS},
        output=[*SERIES, "St", "U_mean", "thrust_mean"],
    )
    assert len(r) == len(series["t"]) == periods * n + 1
    assert np.allclose(r["time"], series["t"], rtol=0, atol=1e-12)
    for name in SERIES:
        assert np.array_equal(r[name], series[name]), name
    last = slice(1 + (periods - 1) * n, 1 + periods * n)
    q = 0.5 * 1000.0 * 1.0**2 * 1.0  # 0.5 rho U^2 L
    assert result["thrust"] > 0.1  # the pitching plate makes a mean thrust
    assert float(np.mean(r["thrust"][last])) == pytest.approx(result["thrust"], rel=1e-12)
    lift = abs(first_harmonic(r["time"][last], r["lateral_force"][last], 2 * math.pi * f))
    assert lift / q == pytest.approx(result["lift_coefficient_amplitude"], rel=1e-9)
    assert r["St"][-1] == pytest.approx(result["St"], rel=1e-12)  # f A / U, A the trailing edge's
    assert r["U_mean"][-1] == pytest.approx(1.0, rel=1e-12)
    # The FMU's own period mean is the trapezoidal rule over the period, the CLI's the mean of its
    # n samples: they differ by (thrust(t) - thrust(t - T)) / 2n, the last period's drift.
    drift = abs(r["thrust"][-1] - r["thrust"][-1 - n]) / (2 * n)
    assert r["thrust_mean"][-1] == pytest.approx(result["thrust"], abs=drift + 1e-9)


def test_a_heave_input_step_is_the_models_amplitude_input(fmu):
    """A step loop (test_fmu's Slave); reference: the Simulation of the same spec with set_inputs(amplitude=h)
    (the plate's amplitude input is its heave), stepped to the same communication points, its
    record interpolated there as the slave does (0.3 s is not a multiple of dt)."""
    values = {"gait": "heave_pitch", **PLATE, **TOWED, **NUMERICS}
    slave = Slave(fmu[1], values).init()
    spec = Spec.model_validate(
        {
            "gait": {"type": "heave_pitch", **PLATE},
            "motion": {"type": "towed", "speed": 1.0},
            "numerics": NUMERICS,
        }
    )
    sim = Simulation(spec, frequency_ramp_periods=1.0)
    t_comm = 0.0
    try:
        for k in range(12):
            if k == 4:
                slave.set("heave", 0.08)
                sim.set_inputs(amplitude=0.08)
            assert slave.step(0.3) == 0
            t_comm += 0.3
            while sim.t < t_comm - 1e-9 * sim.dt:
                sim.step()
            out, rec = slave.outputs(), sim.records()
            for name in ("lateral_force", "thrust", "x"):
                assert out[name] == pytest.approx(
                    interpolate(rec["t"], rec[name], t_comm), rel=1e-12, abs=1e-12
                )
        assert sim.amplitude_at(sim.t)[0] == 0.08 and max(abs(rec["lateral_force"])) > 0.0
    finally:
        slave.close()


@pytest.mark.parametrize(
    ("gait", "name", "value"),
    [("heave_pitch", "amplitude", 0.1), ("heave_pitch", "epsilon", 0.5), ("wave", "pitch", 10.0)],
)
def test_the_other_gaits_parameter_is_refused_at_initialisation(fmu, gait, name, value):
    slave = Slave(fmu[1], {"gait": gait, name: value})
    try:
        with pytest.raises(FMICallException) as refused:
            slave.init()
        assert refused.value.status == 3  # fmi2Error/fmi3Error, the reason logged
        errors = [m for status, m in slave.messages if status == 3]
        assert any(
            f"invalid parameter: {name} = {value!r}: not a variable of gait = {gait!r}" in m for m in errors
        )
    finally:
        slave.close()


def test_the_other_gaits_input_fails_the_step(fmu):
    slave = Slave(fmu[1], {"gait": "heave_pitch", **TOWED}).init()
    try:
        assert slave.step(0.1) == 0
        slave.set("amplitude", 0.1)
        assert slave.step(0.1) == 3
        assert any("input rejected: amplitude = 0.1: not a variable of gait = 'heave_pitch'" in m
                   for _, m in slave.messages)  # fmt: skip
        slave.set("amplitude", 0.2)  # back at its start value: the run goes on
        assert slave.step(0.1) == 0
    finally:
        slave.close()
