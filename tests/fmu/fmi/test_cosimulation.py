"""The Swimmer FMU as a co-simulation host drives it: any communication step, input steps, refusals.

Small numerics (10 panels, 30 steps per period). The FMI 2.0 and 3.0 FMUs are built once per test
process
and pass the same tests (``any_fmu``); the FMI 2.0 one is the reference of the 3.0 one's outputs.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from fmpy import simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from test_fmu import Slave  # noqa: E402  (same folder, on sys.path under pytest)

NUMERICS = {"panels": 10, "steps_per_period": 30}


@pytest.fixture
def fmu_path(built_fmus):  # conftest.py
    return built_fmus(2)


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def any_fmu(request, built_fmus):
    return request.param, built_fmus(request.param)


def test_results_do_not_depend_on_the_communication_step(any_fmu):
    """Reference: the run at h = 1/64 s. Before, h = 0.03 s gave a thrust 2.9 N/m rms off it.

    The common communication times are 1.5 k s; with 25 steps per period (dt = 0.04 s) 1.5 s and
    4.5 s fall between solver steps, so the outputs there are interpolated.
    """
    _version, path = any_fmu
    runs = {}
    for h in (1 / 64, 0.03, 0.1, 0.25):
        r = simulate_fmu(
            str(path),
            stop_time=4.5,
            output_interval=h,
            start_values={**NUMERICS, "steps_per_period": 25, "cp": 0.05},
            output=["U", "thrust", "thrust_mean"],
        )
        assert r["time"][-1] == pytest.approx(4.5, abs=1e-12)
        runs[h] = r
    ref = runs[1 / 64]
    rms = float(np.sqrt(np.mean(ref["thrust"] ** 2)))
    common = np.array([1.5, 3.0, 4.5])
    for h, r in runs.items():
        i = [int(np.argmin(np.abs(r["time"] - t))) for t in common]
        j = [int(np.argmin(np.abs(ref["time"] - t))) for t in common]
        assert np.allclose(r["time"][i], common, atol=1e-9) and np.allclose(ref["time"][j], common, atol=1e-9)
        assert np.allclose(r["U"][i], ref["U"][j], rtol=1e-3, atol=0), h
        assert np.allclose(r["thrust_mean"][i], ref["thrust_mean"][j], rtol=1e-3, atol=0), h
        assert np.all(np.abs(r["thrust"][i] - ref["thrust"][j]) <= 0.01 * rms), h


def test_a_frequency_step_keeps_the_thrust_bounded(any_fmu):
    """A step 1 -> 1.5 Hz at t = 2 s (ramped over one new period): the largest |thrust| from the
    step to one period after the ramp stays within 2x the largest over the periods before and after.
    Before the ramp, the step gave a one-step spike of 724 N/m against 20-50 N/m."""
    signal = np.array(
        [(0.0, 1.0), (2.0, 1.0), (2.0, 1.5), (5.0, 1.5)], dtype=[("time", float), ("frequency", float)]
    )
    r = simulate_fmu(
        str(any_fmu[1]),
        stop_time=5.0,
        output_interval=1 / 64,
        input=signal,
        start_values=NUMERICS,
        output=["thrust", "lateral_force"],
    )
    t, thrust = r["time"], np.abs(r["thrust"])
    assert t[-1] == pytest.approx(5.0, abs=1e-12)
    before = thrust[(t >= 1.0) & (t < 2.0)].max()
    during = thrust[(t >= 2.0) & (t < 2.0 + 1 / 1.5 + 1 / 1.5)].max()
    after = thrust[t >= 5.0 - 2 / 1.5].max()
    assert during <= 2.0 * max(before, after), (before, during, after)


HOST_SCRIPT = textwrap.dedent(
    """
    import gc, sys
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException
    try:
        simulate_fmu(sys.argv[1], stop_time=0.5, output_interval=0.25, start_values={"panels": 2})
    except FMICallException as exc:
        print("refused:", exc)
    else:
        raise SystemExit("panels = 2 was accepted")
    gc.collect()
    r = simulate_fmu(sys.argv[1], stop_time=0.5, output_interval=0.25,
                     start_values={"panels": 10, "steps_per_period": 20})
    gc.collect()
    print("second run to", r["time"][-1], flush=True)
    # A normal exit: pythonfmu's and pythonfmu3's exit-time release of freed memory (upstream
    # issue 229) is mended by the FMU's status front (README, FMU, known limits).
    """
)


@pytest.mark.slow
def test_invalid_parameter_raises_and_the_host_survives(any_fmu, tmp_path):
    version, fmu_path = any_fmu
    script = tmp_path / "host.py"
    script.write_text(HOST_SCRIPT)
    done = subprocess.run(
        [sys.executable, str(script), str(fmu_path)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stdout + done.stderr[-2000:]
    assert f"refused: fmi{version}ExitInitializationMode failed with status 3 (error)" in done.stdout
    # fmpy's default logger prints the reason (status error) just before it raises.
    assert "[ERROR] invalid parameter: panels" in done.stdout
    # The reason reaches the console without debug logging (stderr), naming variable and range.
    assert "invalid parameter: panels" in done.stderr and "4 <= value <= 400" in done.stderr
    assert "second run to 0.5" in done.stdout
    cli = subprocess.run(
        [sys.executable, "-m", "fmpy.cli", "simulate", str(fmu_path)] + ["--start-values", "panels", "2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert cli.returncode != 0 and "invalid parameter: panels" in cli.stderr


def test_rejected_input_raises_from_simulate_fmu(any_fmu, capfd):
    version, fmu_path = any_fmu
    signal = np.array(
        [(0.0, 0.2), (0.5, 0.2), (0.5, 0.7), (1.0, 0.7)], dtype=[("time", float), ("amplitude", float)]
    )
    with pytest.raises(FMICallException, match=rf"fmi{version}DoStep failed with status 3 \(error\)"):
        simulate_fmu(str(fmu_path), stop_time=1.0, output_interval=0.25, input=signal, start_values=NUMERICS)
    assert "input rejected: amplitude = 0.7 m gives A* = amplitude/length = 0.7" in capfd.readouterr().err


def test_fixed_parameters_are_frozen_and_Sw_is_exact_in_initialisation(any_fmu):
    slave = Slave(any_fmu[1], {"amplitude": 0.1, "length": 2.0, "viscosity": 1e-5})
    try:
        sw = slave.get(["Sw"])[0]
        assert sw == pytest.approx(2 * np.pi * 1.0 * 0.1 * 2.0 / 1e-5, rel=1e-12)  # f A L / nu
        slave.init()
        assert slave.step(0.1) == 0
        with pytest.raises(FMICallException) as refused:
            slave.set("length", 3.0)
        assert refused.value.status == 3  # fmi2Error/fmi3Error: the instance stays usable
        assert slave.step(0.1) == 0
        assert any("length: fixed parameters cannot change" in m for _, m in slave.messages)
    finally:
        slave.close()


@pytest.mark.slow
def test_fmi3_fmu_validates_and_runs_a_frequency_step(fmu_path, tmp_path):
    """Built by the CLI; the reference is the FMI 2.0 FMU driven with the same input (same logic)."""
    pytest.importorskip("pythonfmu3")
    from flexswim.clients.cli import main
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu3 = tmp_path / "Swimmer3.fmu"
    assert main(["fmu", "build", "--fmi", "3", "-o", str(fmu3)]) == 0
    assert validate_fmu(str(fmu3)) == []
    md3, md2 = read_model_description(str(fmu3)), read_model_description(str(fmu_path))
    assert md3.fmiVersion == "3.0" and md3.coSimulation.canGetAndSetFMUstate
    names3 = {v.name: v for v in md3.modelVariables if v.causality != "independent"}
    names2 = {v.name: v for v in md2.modelVariables}
    assert set(names3) == set(names2)
    for name, v in names2.items():
        assert (names3[name].causality, names3[name].variability) == (v.causality, v.variability), name
    signal = np.array(
        [(0.0, 1.0), (1.0, 1.0), (1.0, 1.5), (2.0, 1.5)], dtype=[("time", float), ("frequency", float)]
    )
    runs = [
        simulate_fmu(
            str(path),
            stop_time=2.0,
            output_interval=0.125,
            input=signal,
            start_values=NUMERICS,
            output=["x", "U_mean", "thrust"],
        )
        for path in (fmu3, fmu_path)
    ]
    assert runs[0]["time"][-1] == pytest.approx(2.0, abs=1e-12)
    for name in ("x", "U_mean", "thrust"):
        assert np.allclose(runs[0][name], runs[1][name], rtol=1e-12, atol=1e-12), name


def test_cli_refuses_an_unknown_fmi_version(tmp_path, capsys):
    from flexswim.clients.cli import main

    assert main(["fmu", "build", "--fmi", "1", "-o", str(tmp_path / "Swimmer.fmu")]) == 2


@pytest.mark.slow
def test_ssp_system_with_the_speed_controller_runs_in_libcosim(tmp_path):
    """The SSP example: swimmer plus PI controller, connected in the .ssd, run by libcosim. The
    reference is the target speed the controller must reach and hold (within 1 %, from t = 8 s)."""
    pytest.importorskip("libcosimpy", reason="libcosimpy (DNV libcosim) is not installed")
    pytest.importorskip("pyssp_standard")
    from flexswim.clients.examples.ssp_system import build_system, run_in_libcosim

    ssd = build_system(tmp_path / "system")
    assert ssd.name == "SystemStructure.ssd" and (ssd.parent / "resources" / "SpeedController.fmu").is_file()
    result = run_in_libcosim(ssd.parent, stop_time=12.0)
    t, u, f = (np.asarray(result[k]) for k in ("t", "U_mean", "frequency"))
    assert t[-1] == pytest.approx(12.0)
    assert np.all(np.abs(u[t >= 8.0] - 0.8) <= 0.01 * 0.8), u[t >= 8.0]
    assert f[-1] > 1.0  # the controller had to beat faster than f0
