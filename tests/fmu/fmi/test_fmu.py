"""The Swimmer FMU (fmu.fmi: the slaves, their status fronts, the build) in fmpy and libcosimpy hosts.

Small numerics throughout (10 panels, 20 steps per period). Each FMI version's FMU is built once
per session; the tests both must pass take ``any_fmu`` (FMI 2.0, then 3.0) and drive it through
``Slave``, the same verbs over fmpy's FMU2Slave or FMU3Slave. The reference for the step-loop tests
is the Python Simulation driven directly with the same steps.
"""

from __future__ import annotations

import gc
import json
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from flexswim.fmu.model.schema import Spec  # noqa: E402
from flexswim.fmu.model.simulation import Simulation  # noqa: E402
from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)

SMALL = {"panels": 10, "steps_per_period": 20}
OUTPUTS = ["thrust", "lateral_force", "drag", "U", "V", "x", "y", "U_mean", "thrust_mean", "St", "Re", "Sw"]
OUTPUTS += ["residual", "steady", "power", "power_mean", "power_coefficient", "cost_of_transport"]
OUTPUTS += ["froude_efficiency"]
RECORDED = ["thrust", "lateral_force", "drag", "U", "V", "x", "y", "power"]


@pytest.fixture(scope="session")
def fmu_path(built_fmus):
    """The FMI 2.0 FMU."""
    return built_fmus(2)


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def any_fmu(request, built_fmus):
    """The FMI 2.0 and the FMI 3.0 FMU, in turn: the tests they must both pass."""
    return built_fmus(request.param)


ERROR, FATAL = 3, 4  # fmi2Error/fmi3Error and fmi2Fatal/fmi3Fatal: the same numbers in both standards


class Slave:
    """A manual step loop of FMPy's FMU2Slave or FMU3Slave (by the FMU's FMI version), with the
    same verbs for both and the FMU's log collected in ``messages`` as (status, text)."""

    def __init__(self, path, values=None, start_time=0.0, logging_on=True):
        self.md = read_model_description(str(path))
        self.version = int(self.md.fmiVersion[0])
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.dir = extract(str(path))
        self.messages: list[tuple[int, str]] = []
        if self.version == 2:
            self._open2(logging_on, start_time)
        else:
            self._open3(logging_on, start_time)
        for name, value in {**SMALL, **(values or {})}.items():
            self.set(name, value)
        self.t = start_time

    def _open2(self, logging_on, start_time):
        def log(env, instance, status, category, message):
            self.messages.append((status, message.decode()))

        self._callbacks = fmi2CallbackFunctions(
            logger=fmi2CallbackLoggerTYPE(log),
            allocateMemory=fmi2CallbackAllocateMemoryTYPE(),
            freeMemory=fmi2CallbackFreeMemoryTYPE(),
            stepFinished=fmi2StepFinishedTYPE(),
            componentEnvironment=None,
        )
        self.fmu = FMU2Slave(
            guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier="Swimmer", instanceName="swimmer"
        )
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()

    def _open3(self, logging_on, start_time):
        from fmpy.fmi3 import FMU3Slave

        def log(env, status, category, message):
            self.messages.append((status, message.decode()))

        self.fmu = FMU3Slave(
            guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier="Swimmer", instanceName="swimmer"
        )
        self.fmu.instantiate(loggingOn=logging_on, logMessage=log)
        self.fmu.enterInitializationMode(startTime=start_time)

    def init(self):
        self.fmu.exitInitializationMode()
        return self

    def set(self, name, value):
        kind = self.types[name]
        if kind == "String":
            self.fmu.setString([self.vr[name]], [value])
        elif kind in ("Integer", "Int32"):
            (self.fmu.setInteger if self.version == 2 else self.fmu.setInt32)([self.vr[name]], [value])
        else:
            (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)([self.vr[name]], [value])

    def get(self, names):
        get = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return get([self.vr[n] for n in names])

    def outputs(self):
        return dict(zip(OUTPUTS, self.get(OUTPUTS), strict=True))

    def step(self, h):
        """DoStep's status (0 ok, 3 error: a refused step); the time moves on only if completed."""
        try:
            self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        except FMICallException as exc:
            return exc.status
        self.t += h
        return 0

    def get_state(self):
        return self.fmu.getFMUstate() if self.version == 2 else self.fmu.getFMUState()

    def set_state(self, state):
        (self.fmu.setFMUstate if self.version == 2 else self.fmu.setFMUState)(state)

    def free_state(self, state):
        (self.fmu.freeFMUstate if self.version == 2 else self.fmu.freeFMUState)(state)

    def serialize(self, state):
        return (self.fmu.serializeFMUstate if self.version == 2 else self.fmu.serializeFMUState)(state)

    def deserialize(self, blob):
        return (self.fmu.deSerializeFMUstate if self.version == 2 else self.fmu.deserializeFMUState)(blob)

    def save(self):
        """The serialized state."""
        state = self.get_state()
        blob = self.serialize(state)
        self.free_state(state)
        return blob

    def restore(self, blob):
        """Deserialize and set; the status of the first call that failed (0: restored)."""
        state = self.deserialize(blob)
        try:
            self.set_state(state)
        except FMICallException as exc:
            return exc.status
        finally:
            self.free_state(state)
        return 0

    def close(self):
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def small_spec(**gait):
    return Spec.model_validate({"gait": gait, "numerics": SMALL})


def test_model_description_validates_and_comes_from_the_schema(any_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(any_fmu)) == []
    md = read_model_description(str(any_fmu))
    version = int(md.fmiVersion[0])
    assert md.modelName == "Swimmer"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.defaultExperiment is not None
    var = {v.name: v for v in md.modelVariables if v.causality != "independent"}  # FMI 3.0: time
    inputs = {"amplitude", "frequency", "cp", "alpha", "heave"}  # heave: gait = heave_pitch
    assert {n for n, v in var.items() if v.causality == "input"} == inputs
    assert {n for n, v in var.items() if v.causality == "output"} == set(OUTPUTS)
    assert {n for n, v in var.items() if v.causality == "parameter"} == {
        "length", "mass", "density", "viscosity", "epsilon", "wavelength", "panels",
        "steps_per_period", "motion", "towed_speed", "lattice", "gait", "pitch", "phase", "pivot",
    }  # fmt: skip
    assert var["lattice"].start == "quarter" and var["lattice"].type == "String"
    from flexswim.fmu.model.schema import Body, Fluid, WaveGait

    assert var["amplitude"].unit == "m" and float(var["amplitude"].start) == WaveGait().amplitude
    assert var["viscosity"].unit == "m2/s" and var["viscosity"].description == (
        Fluid.model_fields["viscosity"].description
    )
    assert var["mass"].unit == "kg/m" and float(var["mass"].start) == Body().mass
    assert var["thrust"].unit == "N/m" and var["U"].unit == "m/s"
    assert var["St"].unit == ("1" if version == 2 else None)  # pythonfmu3 leaves a unit of 1 out
    assert var["power"].unit == var["power_mean"].unit == "W/m"
    assert var["cost_of_transport"].unit == "J/(kg.m)"
    assert var["froude_efficiency"].unit == var["power_coefficient"].unit == var["St"].unit
    root = ET.fromstring(zipfile.ZipFile(any_fmu).read("modelDescription.xml"))
    base = {u.get("name"): u.find("BaseUnit").attrib for u in root.iter("Unit")}
    assert base["W/m"] == {"kg": "1", "m": "1", "s": "-3"}  # W/m = kg m s^-3
    assert base["J/(kg.m)"] == {"m": "1", "s": "-2"}  # J/(kg m) = m s^-2
    tags = [child.tag for child in root]
    if version == 2:  # FMI 2.0's order: CoSimulation, UnitDefinitions, ...; FMI 3.0's is pythonfmu3's
        assert tags.index("UnitDefinitions") == tags.index("CoSimulation") + 1
    else:
        assert "UnitDefinitions" in tags


def test_simulate_fmu_with_a_frequency_step_runs_to_the_stop_time(any_fmu):
    signal = np.array(
        [(0.0, 1.0), (1.0, 1.0), (1.0, 1.5), (2.0, 1.5)], dtype=[("time", float), ("frequency", float)]
    )
    result = simulate_fmu(
        str(any_fmu),
        stop_time=2.0,
        output_interval=0.125,  # the communication step (step_size is not used for co-simulation)
        input=signal,
        start_values=SMALL,
        output=["x", "U", "frequency", "St"],
    )
    assert result["time"][-1] == pytest.approx(2.0, abs=1e-12)  # a discarded step truncates the result
    assert np.all(result["frequency"][result["time"] > 1.0] == 1.5)
    assert np.all(np.isfinite(result["x"])) and result["x"][-1] > 0.0


def test_step_loop_matches_the_python_simulation(any_fmu):
    """Reference: the Simulation stepped at its own dt, inputs applied at the first solver step at or
    after their communication point, outputs interpolated (the slave's cubic) at that point."""
    from flexswim.fmu.fmi.flexswim_swimmer_fmu import interpolate

    schedule = [(0.03, {}), (0.11, {}), (0.2, {"cp": 0.01}), (0.07, {"amplitude": 0.15, "cp": 0.02})]
    slave = Slave(any_fmu).init()
    sim = Simulation(small_spec())
    t_comm = 0.0
    try:
        for i in range(24):
            h, changes = schedule[i % 4] if i < 4 else (schedule[i % 4][0], {})
            for name, value in changes.items():
                slave.set(name, value)
            if changes:
                sim.set_inputs(**changes)
            assert slave.step(h) == 0
            t_comm += h
            while sim.t < t_comm - 1e-9 * sim.dt:
                sim.step()
            out = slave.outputs()
            rec = sim.records()
            for name in RECORDED:
                ref = interpolate(rec["t"], rec[name], t_comm)
                assert out[name] == pytest.approx(ref, rel=1e-12, abs=1e-12), name
            U_mean, f, A = out["U_mean"], sim.inputs.frequency, sim.amplitude_at(t_comm)[0]
            assert out["St"] == pytest.approx(f * A / abs(U_mean), rel=1e-12)
            assert out["Re"] == pytest.approx(abs(U_mean) * 1.0 / 1e-6, rel=1e-12)
            assert out["Sw"] == pytest.approx(2 * np.pi * f * A * 1.0 / 1e-6, rel=1e-12)
    finally:
        slave.close()


@pytest.mark.parametrize("serialize", [False, True], ids=["get-set", "serialize"])
def test_restored_state_replays_identically(any_fmu, serialize):
    slave = Slave(any_fmu).init()
    try:
        for _ in range(6):
            slave.step(0.1)
        t1 = slave.t
        state = slave.get_state()
        if serialize:
            blob = slave.serialize(state)
            slave.free_state(state)
        first = []
        for k in range(8):
            slave.set("frequency", 1.0 + 0.05 * k)
            slave.step(0.1)
            first.append(slave.outputs())
        if serialize:
            state = slave.deserialize(blob)
        slave.set_state(state)
        slave.t = t1
        slave.set("frequency", 1.0)
        assert slave.outputs()["x"] != first[-1]["x"]
        for k in range(8):
            slave.set("frequency", 1.0 + 0.05 * k)
            assert slave.step(0.1) == 0
            assert slave.outputs() == first[k]
        slave.free_state(state)
    finally:
        slave.close()


def test_mean_speed_does_not_depend_on_the_communication_step(any_fmu):
    T = 1.0
    speeds = {}
    for n_per_T in (7, 4, 0.5):
        slave = Slave(any_fmu).init()
        try:
            h, x18 = T / n_per_T, None
            for k in range(round(20 * n_per_T)):
                assert slave.step(h) == 0
                if k + 1 == round(18 * n_per_T):
                    x18 = slave.outputs()["x"]
            assert slave.t == pytest.approx(20 * T)
            speeds[n_per_T] = (slave.outputs()["x"] - x18) / (2 * T)
        finally:
            slave.close()
    ref = speeds[4]
    assert ref > 0.1
    for n, U in speeds.items():
        assert U == pytest.approx(ref, rel=0.005), (n, speeds)


@pytest.mark.parametrize("logging_on", [True, False], ids=["debug-logging", "no-debug-logging"])
def test_invalid_parameter_is_refused_at_initialisation_with_its_name(any_fmu, logging_on):
    """fmiError with the reason logged, with or without debug logging (the status fronts, build.py).

    pythonfmu's and pythonfmu3's own binaries returned fmiFatal (pythonfmu sent the reason to the
    logger only under debug logging); their generic "Fatal py exception" line is no longer passed on.
    """
    slave = Slave(any_fmu, {"panels": 3}, logging_on=logging_on)
    try:
        with pytest.raises(FMICallException) as refused:
            slave.init()
        assert refused.value.status == ERROR
        errors = [m for status, m in slave.messages if status == ERROR]
        assert any("invalid parameter" in m and "panels" in m and "numerics." not in m for m in errors)
        assert not [m for status, m in slave.messages if status == FATAL]
    finally:
        slave.close()


LINUX = {2: "binaries/linux64", 3: "binaries/x86_64-linux"}  # the Linux binary's folder


def exported(binary: bytes, tmp_path: Path) -> set[str]:
    """The FMI functions a shared library exports (binutils' nm)."""
    path = tmp_path / "lib.so"
    path.write_bytes(binary)
    done = subprocess.run(
        ["nm", "-D", "--defined-only", str(path)], capture_output=True, text=True, check=True
    )
    return {line.split()[-1] for line in done.stdout.splitlines() if line.split()[-1].startswith("fmi")}


def test_the_fmi3_front_exports_every_function_of_pythonfmu3s_binary(built_fmus, tmp_path):
    """Generated from the FMI 3.0 header (status_shim3.py): the front answers every function the
    wrapper answers, and the header's others."""
    if shutil.which("nm") is None:
        pytest.skip("binutils' nm is not installed")
    from flexswim.fmu.fmi import status_shim3

    with zipfile.ZipFile(built_fmus(3)) as z:
        front = exported(z.read(f"{LINUX[3]}/Swimmer.so"), tmp_path)
        wrapper = exported(z.read(f"{LINUX[3]}/Swimmer.pythonfmu.so"), tmp_path)
    header = (status_shim3.export_sources() / "fmi" / "fmi3FunctionTypes.h").read_text()
    assert {name for name, _params in status_shim3.functions(header)} <= front
    assert {n for n in wrapper if n.startswith("fmi3")} <= front
    assert len(front) > 60


def test_fmi3_functions_pythonfmu3_implements_by_throwing_are_refused(built_fmus):
    """pythonfmu3 implements fmi3GetFloat32 (among 30: status_shim3.throwing_functions) by throwing
    a C++ exception through C, which terminates the host; the front answers fmi3Error instead, with
    its reason, and the instance goes on."""
    slave = Slave(built_fmus(3)).init()
    try:
        with pytest.raises(FMICallException) as refused:
            slave.fmu.getFloat32([slave.vr["x"]], 1)
        assert refused.value.status == ERROR
        assert any(
            "fmi3GetFloat32 is not supported by this FMU" in m for s, m in slave.messages if s == ERROR
        )
        assert slave.step(0.1) == 0
    finally:
        slave.close()


def test_the_fmu_binary_is_the_status_front_over_pythonfmu(any_fmu):
    version = int(read_model_description(str(any_fmu)).fmiVersion[0])
    with zipfile.ZipFile(any_fmu) as z:
        names = set(z.namelist())
    assert {f"{LINUX[version]}/Swimmer.so", f"{LINUX[version]}/Swimmer.pythonfmu.so"} <= names


def test_debug_messages_follow_the_hosts_logging_setting(any_fmu):
    """Status ok messages (the slave's debug log, category logAll) reach the host only when it turned
    logging on, and only for the categories it named in SetDebugLogging (none named: all). Without
    the front, pythonfmu3 passed them whatever the setting."""
    cases = {"off": (False, None), "on": (True, None), "other category": (True, ["logStatusError"]),
             "its category": (True, ["logAll"])}  # fmt: skip
    seen = {}
    for label, (on, categories) in cases.items():
        slave = Slave(any_fmu, logging_on=False)
        try:
            if categories is not None or on:
                slave.fmu.setDebugLogging(on, categories or [])
            slave.init()
            seen[label] = any(status == 0 and m.startswith("initialised: ") for status, m in slave.messages)
        finally:
            slave.close()
    assert seen == {"off": False, "on": True, "other category": False, "its category": True}


def test_invalid_motion_mode_is_refused(any_fmu):
    slave = Slave(any_fmu, {"motion": "dragged"})
    try:
        with pytest.raises(FMICallException) as refused:
            slave.init()
        assert refused.value.status == ERROR
        assert any("motion" in m and "towed" in m for _, m in slave.messages)
    finally:
        slave.close()


def test_towed_mode_keeps_the_towed_speed(any_fmu):
    slave = Slave(any_fmu, {"motion": "towed", "towed_speed": 0.7}).init()
    try:
        for _ in range(4):
            assert slave.step(0.25) == 0
        out = slave.outputs()
        assert out["U"] == 0.7 and out["x"] == pytest.approx(0.7, rel=1e-12)
    finally:
        slave.close()


def test_invalid_input_fails_the_step_with_a_reason(any_fmu):
    slave = Slave(any_fmu).init()
    try:
        assert slave.step(0.1) == 0
        slave.set("amplitude", 0.9)  # A* = 0.9 > 0.5
        x = slave.outputs()["x"]
        assert slave.step(0.1) == ERROR  # refused, loudly
        assert slave.outputs()["x"] == x
        assert any("input rejected" in m and "amplitude" in m for _, m in slave.messages)
    finally:
        slave.close()


SLAVE_MODULES = {2: "flexswim_swimmer_fmu", 3: "flexswim_swimmer_fmu3"}  # as the FMU imports them


def test_numerical_failure_fails_the_step_with_a_reason(any_fmu, monkeypatch):
    slave = Slave(any_fmu).init()
    # The FMU runs its own bundled model core: patch the class its slave module uses, and raise
    # that core's SimulationFailed (the installed package's class is another class).
    bundled = sys.modules[SLAVE_MODULES[slave.version]].core

    def fail(self, dt=None):
        self.status, self.failure = "failed", "non-finite flow solution (injected)"
        raise bundled.SimulationFailed(self.failure)

    try:
        assert slave.step(0.1) == 0
        monkeypatch.setattr(bundled.Simulation, "step", fail)
        assert slave.step(0.1) == ERROR
        assert any("failed: non-finite flow solution (injected)" in m for _, m in slave.messages)
    finally:
        slave.close()


def test_an_unexpected_exception_is_reported_and_leaves_the_host_intact(any_fmu, monkeypatch):
    """pythonfmu (and pythonfmu3) releases the slave, its class and its log queue once too often
    for any exception that leaves an FMI call; the guard balances every one. A KeyError from inside
    a step (not a refusal the slave raises itself) is reported as an internal error, and after
    freeInstance the slave's objects are still alive (a freed log queue reads as a garbage
    reference count)."""

    def defect(self, dt=None):
        raise KeyError("injected defect")

    def swimmers():
        return {id(o): o for o in gc.get_objects() if type(o).__name__ == "Swimmer"}

    gc.collect()
    before = swimmers()
    slave = Slave(any_fmu).init()
    bundled = sys.modules[SLAVE_MODULES[slave.version]]
    (swimmer,) = [o for key, o in swimmers().items() if key not in before]
    assert isinstance(swimmer, bundled.Swimmer)
    queue_refs = sys.getrefcount(swimmer.log_queue)
    try:
        monkeypatch.setattr(bundled.core.Simulation, "step", defect)
        for _ in range(3):  # three exceptions: one unbalanced release each without the guard
            assert slave.step(0.1) == ERROR
    finally:
        slave.close()
    assert any("internal error in do_step: KeyError: 'injected defect'" in m for _, m in slave.messages)
    gc.collect()
    # Before: the instance dict and pythonfmu hold the queue; after freeInstance only the dict does
    # (counted outside the assert: pytest's rewritten assert holds its operands).
    queue_refs_after = sys.getrefcount(swimmer.log_queue)
    assert queue_refs_after == queue_refs - 1


LIBCOSIM_SCRIPT = textwrap.dedent(
    """
    import json, sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=250_000_000)  # ns
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=sys.argv[1], instance_name="swimmer"))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    ref = {}
    for v in ex.slave_variables(slave_index=idx):
        ref[v.name.decode() if isinstance(v.name, bytes) else v.name] = v.reference
    ex.integer_initial_value(slave_index=idx, variable_reference=ref["panels"], value=10)
    ex.integer_initial_value(slave_index=idx, variable_reference=ref["steps_per_period"], value=20)
    ok = ex.simulate_until(target_time=2_000_000_000)
    x, U = obs.last_real_values(slave_index=idx, variable_references=[ref["x"], ref["U"]])
    print(json.dumps({"ok": ok, "time": ex.status().current_time, "x": x, "U": U}))
    """
)


@pytest.mark.slow
def test_runs_in_libcosim(fmu_path, tmp_path):
    pytest.importorskip("libcosimpy", reason="libcosimpy (DNV libcosim) is not installed")
    script = tmp_path / "cosim.py"
    script.write_text(LIBCOSIM_SCRIPT)
    # A separate process: libcosim loads the FMU's binary, which embeds this interpreter.
    done = subprocess.run(
        [sys.executable, str(script), str(fmu_path)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["ok"] and result["time"] == 2_000_000_000
    sim = Simulation(small_spec())
    sim.advance(2.0)
    assert result["x"] == pytest.approx(sim.position[0], rel=1e-9)
    assert result["U"] == pytest.approx(sim.velocity[0], rel=1e-9)


def test_speed_controller_reaches_and_holds_the_target(fmu_path, tmp_path):
    from flexswim.clients.examples.speed_controller import plot, run

    target = 0.8
    result = run(fmu_path, target=target, stop_time=12.0)
    late = result["t"] >= 8.0
    assert np.all(np.abs(result["mean_U"][late] - target) <= 0.02 * target)
    assert result["frequency"][-1] > 1.0  # the controller had to beat faster than f0
    plot(result, target, tmp_path / "speed.png")
    assert (tmp_path / "speed.png").stat().st_size > 0


def test_cli_fmu_build(tmp_path):
    from flexswim.clients.cli import main

    out = tmp_path / "out" / "Swimmer.fmu"
    assert main(["fmu", "build", "-o", str(out)]) == 0
    assert zipfile.is_zipfile(out)
    assert main(["fmu", "build", "-o", str(tmp_path / "Swimmer.zip")]) == 2


def test_the_fmu_carries_the_model_core_and_its_face_only_and_runs_its_own_copy(any_fmu):
    """resources/ holds the model core (flexswim_model/) and the FMU face (the slave and its core
    module), not the studies, figures, service or clients; and the slave runs that bundled copy under
    a private name even though this host process has imported the installed model core."""
    import flexswim.fmu.model.simulation as installed

    with zipfile.ZipFile(any_fmu) as z:
        names = [n for n in z.namelist() if n.startswith("resources/")]
    version = int(read_model_description(str(any_fmu)).fmiVersion[0])
    core = {n.split("/")[2] for n in names if n.startswith("resources/flexswim_model/")}
    assert {
        "schema.py",
        "lattice.py",
        "vortex.py",
        "panel.py",
        "simulation.py",
        "steady.py",
        "linear.py",
    } <= core
    assert f"resources/{SLAVE_MODULES[version]}.py" in names
    for unwanted in ("studies", "figures", "sweep", "fits", "service", "clients"):
        assert not any(unwanted in n for n in names), unwanted
    slave = Slave(any_fmu).init()
    try:
        assert slave.step(0.1) == 0
        face = sys.modules[SLAVE_MODULES[version]].core
        assert face.MODEL_PACKAGE.startswith("_flexswim_fmu_model_")
        assert face.Simulation is not installed.Simulation
        bundled = Path(sys.modules[face.MODEL_PACKAGE].__file__).resolve()
        assert bundled.parent.name == "flexswim_model"
        assert Path(installed.__file__).resolve().parent != bundled.parent
    finally:
        slave.close()
