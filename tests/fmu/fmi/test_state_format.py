"""Serialized FMU states in a format that cannot run code (fmu/model/snapshot.py, swimmer_core).

Through fmpy, for the FMI 2.0 and the FMI 3.0 FMU (each built once per test process): a crafted pickle
that would write a file, random bytes, a truncated state, a state of another format or model version
or interface, a non-finite or mistyped value, each given to DeSerializeFMUstate and SetFMUstate, is
refused with the reason in the FMU's log, writes nothing, leaves the instance as it was, and the same
instance then restores a valid state and goes on exactly as the run it was saved from. A state also
restores into a fresh instance. The reference for "exactly" is the FMU's own run after the save.

Without the model: the layout covers every attribute of the Simulation and its parts (a new one
must be stored or named as derived), and states round-trip bit-identically for both lattices, both
shedding schemes, free and towed, across wake growth and far-wake clustering.
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import struct

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from flexswim.fmu import __version__  # noqa: E402
from flexswim.fmu.fmi.build import build_fmu  # noqa: E402
from flexswim.fmu.model import snapshot  # noqa: E402
from flexswim.fmu.model.panel import BodyState, FlowSolution  # noqa: E402
from flexswim.fmu.model.schema import Spec  # noqa: E402
from flexswim.fmu.model.simulation import Inputs, Simulation  # noqa: E402
from flexswim.fmu.model.wake import Wake  # noqa: E402
from test_fmu import Slave  # noqa: E402  (same folder, on sys.path under pytest)

SMALL = {"panels": 10, "steps_per_period": 20}
WATCHED = ["x", "U", "thrust", "U_mean", "residual"]
# The status of a refused SetFMUstate: fmi2Error and fmi3Error (the status fronts, build.py).
REFUSED = 3


class Host(Slave):
    """test_fmu's step loop (FMI 2.0 or 3.0), initialised, watching a few outputs."""

    def __init__(self, path):
        super().__init__(path)
        self.init()

    def outputs(self):
        return self.get(WATCHED)


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def fmu(request, built_fmus):  # conftest.py
    return request.param, built_fmus(request.param)


def open_host(fmu):
    version, path = fmu
    return Host(path)


class WritesAFile:
    """Unpickled, this opens ``path`` for writing (pickle calls open(path, 'w'))."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def edit_header(blob: bytes, edit) -> bytes:
    """A valid state with its JSON header changed by ``edit`` (in place), lengths kept consistent."""
    start = len(snapshot.MAGIC) + 8
    size = int.from_bytes(blob[len(snapshot.MAGIC) : start], "little")
    header = json.loads(blob[start : start + size])
    edit(header)
    text = json.dumps(header).encode()
    return snapshot.MAGIC + len(text).to_bytes(8, "little") + text + blob[start + size :]


def crafted(name: str, valid: bytes, tmp_path):
    """A state this FMU did not write, and the words the refusal must log."""
    if name == "pickle that writes a file":
        return pickle.dumps(WritesAFile(tmp_path / "written-by-the-state")), "not a flexswim state"
    if name == "random bytes":
        return np.random.default_rng(26).bytes(4096), "not a flexswim state"
    if name == "random bytes after the magic":
        return snapshot.MAGIC + np.random.default_rng(27).bytes(4096), "truncated"
    if name == "truncated":
        return valid[: len(valid) // 2], "truncated"
    if name == "one byte short":
        return valid[:-1], "truncated"
    if name == "another model version":
        return edit_header(valid, lambda h: h.update(model_version="0.2.0")), "model version '0.2.0'"
    if name == "another format version":
        return edit_header(valid, lambda h: h.update(format=2)), "format version 2"
    if name == "another interface":
        return edit_header(valid, lambda h: h.update(interface="0" * 64)), "another interface"
    if name == "non-finite number":
        return edit_header(valid, lambda h: h["extra"]["slave"].update(t_comm=1e999)), "non-finite"
    if name == "a string for an int":
        return edit_header(valid, lambda h: h["simulation"]["state"].update(steps="6")), "state.steps"
    if name == "a wake count past its arrays":
        wake = lambda h: h["simulation"]["state"]["flow"]["wake"]  # noqa: E731
        return edit_header(valid, lambda h: wake(h).update(n=10**6)), "wake: counts"
    raise AssertionError(name)


CRAFTED = [
    "pickle that writes a file", "random bytes", "random bytes after the magic", "truncated",
    "one byte short", "another model version", "another format version", "another interface",
    "non-finite number", "a string for an int", "a wake count past its arrays",
]  # fmt: skip


def test_the_crafted_pickle_would_write_a_file(tmp_path):
    """The pickle case is live: unpickled, it creates the file (so its absence below means something)."""
    target = tmp_path / "written-by-the-state"
    pickle.loads(pickle.dumps(WritesAFile(target))).close()
    assert target.exists()


@pytest.mark.parametrize("case", CRAFTED)
def test_a_state_this_fmu_did_not_write_is_refused_and_the_instance_goes_on(fmu, case, tmp_path):
    host = open_host(fmu)
    try:
        for _ in range(6):
            assert host.step(0.1) == 0
        valid, t_saved = host.save(), host.t
        after = []
        for _ in range(4):
            assert host.step(0.1) == 0
            after.append(host.outputs())
        blob, reason = crafted(case, valid, tmp_path)
        host.messages.clear()
        assert host.restore(blob) == REFUSED
        assert not (tmp_path / "written-by-the-state").exists()
        logged = [m for status, m in host.messages if status == REFUSED]  # at status error
        assert any("FMU state refused" in m and reason in m for m in logged), host.messages
        assert not [m for status, m in host.messages if status > REFUSED]  # no fatal line
        assert host.outputs() == after[-1]  # the refusal changed nothing
        assert host.restore(valid) == 0
        host.t = t_saved
        for k in range(4):
            assert host.step(0.1) == 0
            assert host.outputs() == after[k]
    finally:
        host.close()


def test_a_state_restores_into_a_fresh_instance(fmu):
    first = open_host(fmu)
    try:
        for _ in range(7):
            assert first.step(0.1) == 0
        blob, t_saved = first.save(), first.t
        expected = []
        for _ in range(5):
            assert first.step(0.1) == 0
            expected.append(first.outputs())
    finally:
        first.close()
    second = open_host(fmu)
    try:
        assert second.restore(blob) == 0
        second.t = t_saved
        for k in range(5):
            assert second.step(0.1) == 0
            assert second.outputs() == expected[k]
    finally:
        second.close()


def test_an_fmi2_state_is_refused_by_the_fmi3_fmu(tmp_path):
    """The interface hash covers the variables: FMI 3.0 has ``time``, so the two do not mix."""
    pytest.importorskip("pythonfmu3")
    two = Host(build_fmu(tmp_path / "two" / "Swimmer.fmu", fmi=2))
    try:
        assert two.step(0.1) == 0
        blob = two.save()
    finally:
        two.close()
    three = Host(build_fmu(tmp_path / "three" / "Swimmer.fmu", fmi=3))
    try:
        assert three.restore(blob) == REFUSED
        assert any("another interface" in m for _, m in three.messages)
        assert three.step(0.1) == 0
    finally:
        three.close()


# -- the format without the FMU -------------------------------------------------------------------
def spec_of(lattice="quarter", shedding="segment", motion=None, **gait):
    numerics = {**SMALL, "lattice": lattice, "shedding": shedding, "wake_cutoff": 1.5}
    data = {"gait": gait or {"type": "wave"}, "motion": motion or {"type": "free"}, "numerics": numerics}
    return Spec.model_validate(data)


CASES = {
    "quarter free": spec_of(),
    "quarter towed": spec_of(motion={"type": "towed", "speed": 0.7}),
    "node segment free": spec_of("node"),
    "node point towed": spec_of("node", "point", {"type": "towed", "speed": 0.7}),
    "plate towed": spec_of(motion={"type": "towed", "speed": 1.0}, type="heave_pitch", heave=0.05, pitch=0.1),
}


@pytest.mark.parametrize("name", CASES)
def test_states_round_trip_bit_identically(name):
    """Saved before the first step, during an input ramp, and after the wake has frozen, grown past
    its first 1024 places and clustered: each restored copy steps on exactly as the original."""
    sim = Simulation(CASES[name], frequency_ramp_periods=1.0)
    saved = [snapshot.dump(sim, "i", {"at": 0})]
    amplitude = 0.04 if CASES[name].gait.type == "heave_pitch" else 0.15
    for i in range(1100):
        if i == 30:
            sim.set_inputs(frequency=1.3, amplitude=amplitude)
        sim.step()
        if i in (40, 1099):
            saved.append(snapshot.dump(sim, "i", {"at": i}))
    assert sim.flow.wake.x.shape[0] > 1024 and sim.flow.wake.n_clustered > 0
    for blob in saved:
        copy, extra = snapshot.load(blob, "i")
        original, _ = snapshot.load(blob, "i")  # the same state, stepped as the reference
        assert copy.steps == original.steps and extra["at"] in (0, 40, 1099)
        for _ in range(25):
            original.step()
            copy.step()
        a, b = original.records(), copy.records()
        assert all(np.array_equal(a[k], b[k]) for k in a)
    # ... and the loaded state is the original's, not only self-consistent:
    late, _ = snapshot.load(saved[-1], "i")
    sim.step()
    late.step()
    assert np.array_equal(sim.records()["thrust"], late.records()["thrust"])
    assert np.array_equal(sim.flow.wake.x, late.flow.wake.x)


@pytest.mark.parametrize("lattice", ["quarter", "node"])
def test_the_layout_names_every_attribute(lattice):
    """Each attribute of a running Simulation, its flow, wake, body, solutions and inputs is either
    stored (snapshot.LAYOUT) or rebuilt from the spec (snapshot.DERIVED); the rebuilt ones equal the
    running sim's. A new attribute fails here until the state format says what to do with it."""
    sim = Simulation(spec_of(lattice), frequency_ramp_periods=1.0)
    for _ in range(5):
        sim.step()
    stored = set(snapshot.SIMULATION) - {"gait_amplitude"}
    assert set(vars(sim)) == stored | {"gait"} | set(snapshot.DERIVED["simulation"]) - {"gait_amplitude"}
    flow_kinds = snapshot.LAYOUT["flow"][lattice]
    assert set(vars(sim.flow)) == set(flow_kinds) | set(snapshot.DERIVED[lattice])
    for cls, kinds in ((FlowSolution, snapshot.SOLUTION), (BodyState, snapshot.BODY), (Wake, snapshot.WAKE),
                       (Inputs, snapshot.INPUTS)):  # fmt: skip
        assert {f.name for f in dataclasses.fields(cls)} == set(kinds), cls
    fresh = Simulation(sim.spec, frequency_ramp_periods=1.0)
    for name in ("dt", "towed", "frequency_ramp_periods"):
        assert getattr(fresh, name) == getattr(sim, name)
    for name in ("length", "rho", "delta2", "wake_cutoff"):
        assert getattr(fresh.flow, name) == getattr(sim.flow, name)
    assert Spec.model_validate(json.loads(sim.spec.canonical_json())) == sim.spec


def test_a_non_finite_state_is_not_written():
    sim = Simulation(spec_of())
    for _ in range(3):
        sim.step()
    sim.flow.wake.x[0] = np.nan
    with pytest.raises(snapshot.StateError, match="non-finite"):
        snapshot.dump(sim, "i", {})


def test_arrays_are_raw_little_endian_bytes_after_a_json_header():
    """The layout the module docstring states: magic, header length, JSON, then the arrays' bytes."""
    sim = Simulation(spec_of())
    sim.step()
    blob = snapshot.dump(sim, "i", {})
    assert blob.startswith(snapshot.MAGIC)
    start = len(snapshot.MAGIC) + 8
    (size,) = struct.unpack("<Q", blob[len(snapshot.MAGIC) : start])
    header = json.loads(blob[start : start + size])
    assert header["format"] == snapshot.FORMAT_VERSION and header["model_version"] == __version__
    sizes = [np.dtype(a["dtype"]).itemsize * int(np.prod(a["shape"])) for a in header["arrays"]]
    assert start + size + sum(sizes) == len(blob)
    offset = start + size + sum(sizes[: header["simulation"]["state"]["position"]])
    assert np.frombuffer(blob, "<f8", 2, offset).tolist() == sim.position.tolist()
