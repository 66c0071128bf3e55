"""A Simulation's whole state as bytes that cannot run code: a versioned, typed format.

Layout: MAGIC, the header's length (8 bytes, little-endian), the header (UTF-8 JSON), then the raw
bytes of the arrays the header lists, back to back. The header holds the format and model versions,
the caller's ``interface`` (a hash the loader must match: an FMU's variables, say), the caller's own
``extra`` JSON, and the simulation as a tree: its spec (the schema's JSON), and every piece of its
state by name, each a JSON number, string, boolean or null, or an index into the array list (dtype
and shape given there). What each name holds is fixed here (LAYOUT: the kinds, the array shapes in
terms of the spec's sizes), not by the file: the loader builds a fresh Simulation from the stored
spec and assigns it the stored values, refusing (StateError) anything else: another magic, format
or model version or interface, a size that disagrees with the header, a float or array that is not
finite, a name missing or unknown, a value of another kind or shape. The shapes and indices are
checked because the jitted kernels do not check bounds.

What is not stored is rebuilt from the spec (the gait's shape, the lattice's stations and constants,
dt) or is a cache recomputed on demand (the shape of the last phase, a step's shared part, the node
lattice's backward-difference stacks); the gait's one changing value, its amplitude, is stored.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
from pydantic import ValidationError

from . import __version__
from .panel import BACKWARD_ORDER, BodyState, FlowSolution
from .schema import Spec
from .simulation import RECORD_FIELDS, Inputs, Simulation
from .vortex import MULTIPOLE_TERMS
from .wake import CLUSTER_SIZE, Wake

MAGIC = b"\x89flexswim-state\n"
FORMAT_VERSION = 1
DTYPES = ("<f8", "<i8", "<c16")
MAX_HEADER = 1 << 26  # bytes: a header longer than this is not one this module wrote
HEADER_KEYS = {"format", "model_version", "interface", "arrays", "extra", "simulation"}


class StateError(ValueError):
    """A serialized state refused; the message says why."""


# -- kinds ------------------------------------------------------------------------------------------
FLOAT, INT, BOOL, STR = "float", "int", "bool", "str"


@dataclass(frozen=True)
class Arr:
    """A numpy array of this dtype and shape: ints, or names of sizes (N panels, S stations, G body
    vortices, LAG lagged terms, T multipole terms, F record fields; any other name is bound at its
    first use within one record and must agree after)."""

    shape: tuple[int | str, ...]
    dtype: str = "<f8"


@dataclass(frozen=True)
class Opt:
    """None, or a value of the kind."""

    kind: Kind


@dataclass(frozen=True)
class Seq:
    """A list of up to max_len values of the kind."""

    item: Kind
    max_len: int


@dataclass(frozen=True)
class Tup:
    """A tuple of fixed length, one kind per place."""

    items: tuple[Kind, ...]


@dataclass(frozen=True)
class Choice:
    """One of these strings."""

    values: tuple[str, ...]


Kind: TypeAlias = "str | Arr | Opt | Seq | Tup | Choice | dict[str, Kind]"  # a dict: a record

VEC = Arr((2,))
RAMP = Opt(Tup((FLOAT, FLOAT, FLOAT, FLOAT)))
SOLUTION: dict[str, Kind] = {
    "t": FLOAT,
    "gamma": Arr(("G",)),
    "gamma_new": FLOAT,
    "x_new": FLOAT,
    "y_new": FLOAT,
    "mu": Arr(("N",)),
    "force_pressure": VEC,
    "force_impulse": VEC,
    "suction": VEC,
    "impulse": VEC,
    "panel_load": Arr(("N",)),
    "slip": Opt(Arr(("N",))),
    "velocity": Opt(VEC),
    "attached_xi": Opt(Arr(("A",))),
    "attached_x": Opt(Arr(("A",))),
    "attached_y": Opt(Arr(("A",))),
    "tail_xi": FLOAT,
    "lagged": Opt(Arr(("LAG",))),
    "lam": Opt(FLOAT),
    "body_impulse": Opt(VEC),
    "bound_total": FLOAT,
    "tail_term": Opt(VEC),
}
BODY: dict[str, Kind] = {
    **{name: Arr(("S",)) for name in ("x", "y", "u", "v")},
    **{name: Opt(Arr(("S",))) for name in ("tx", "ty")},
}
WAKE: dict[str, Kind] = {
    **{name: Arr(("W",)) for name in ("x", "y", "gamma", "u_prev", "v_prev", "u_prev2", "v_prev2")},
    "age": Arr(("W",), "<i8"),
    "n": INT,
    "first_active": INT,
    "frozen_circulation": FLOAT,
    "frozen_impulse": VEC,
    "n_clustered": INT,
    "cluster_x": Arr(("K",)),
    "cluster_y": Arr(("K",)),
    "cluster_coef": Arr(("K", "T"), "<c16"),
    "attached_xi": Seq(FLOAT, 1 << 20),
}
INPUTS: dict[str, Kind] = {name: FLOAT for name in ("amplitude", "frequency", "cp", "alpha")}
FLOW: dict[str, Kind] = {
    "wake": WAKE,
    "history": Seq(SOLUTION, BACKWARD_ORDER),
    "body": Opt(BODY),
    "_u_tail": VEC,
    "t": FLOAT,
    "_last_dt": Opt(FLOAT),
    "_last_dt2": Opt(FLOAT),
}
QUARTER_FLOW: dict[str, Kind] = {
    **FLOW,
    "_lam": Arr(("M",)),
    "_G": Arr(("M",)),
    "_shed_from": Arr(("C",)),
    "_shed_mid": Arr(("C",)),
}
SIMULATION: dict[str, Kind] = {
    "t": FLOAT,
    "theta": FLOAT,
    "position": VEC,
    "velocity": VEC,
    "mass": VEC,
    "status": Choice(("ready", "running", "failed")),
    "failure": Opt(STR),
    "steps": INT,
    "_rec": Arr(("R", "F")),  # the recorded rows only (_n_rec = R)
    "solution": Opt(SOLUTION),
    "inputs": INPUTS,
    "_ramp": RAMP,
    "_f_ramp": RAMP,
    "_motion": Seq(Tup((VEC, VEC)), BACKWARD_ORDER),
    "settled_at": Opt(FLOAT),
    "gait_amplitude": FLOAT,  # the gait's one changing value
}
LAYOUT = {"simulation": SIMULATION, "flow": {"quarter": QUARTER_FLOW, "node": FLOW}}
# Attributes rebuilt from the spec, and caches recomputed on demand (not stored).
DERIVED = {
    "simulation": ("spec", "flow", "gait", "dt", "towed", "frequency_ramp_periods", "_n_rec", "_shape_cache"),
    "quarter": ("length", "rho", "delta2", "wake_cutoff", "panels", "h", "stations", "step_cache"),
    "node": ("length", "rho", "delta2", "wake_cutoff", "shedding")
    + ("_mu_stack", "_imp_stack", "_stack_key", "_stack_t"),
}


def layout_description() -> str:
    """LAYOUT and the recorded fields (the columns of ``_rec``) as text, for a hash of what a state
    holds (a changed layout, or a record field added, changes it)."""
    return json.dumps({**_describe(LAYOUT), "record": list(RECORD_FIELDS)}, sort_keys=True)


def _describe(kind: Any) -> Any:
    if isinstance(kind, dict):
        return {k: _describe(v) for k, v in kind.items()}
    if isinstance(kind, tuple):
        return [_describe(v) for v in kind]
    if isinstance(kind, str | int):
        return kind
    return [type(kind).__name__, *(_describe(v) for v in vars(kind).values())]


# -- Simulation <-> tree ----------------------------------------------------------------------------
def _fields(obj: Any, names: Iterable[str]) -> dict[str, Any]:
    return {name: getattr(obj, name) for name in names}


def _simulation_values(sim: Simulation) -> dict[str, Any]:
    values = _fields(sim, SIMULATION.keys() - {"_rec", "solution", "inputs", "gait_amplitude"})
    values["_rec"] = sim._rec[: sim._n_rec]
    values["solution"] = None if sim.solution is None else _fields(sim.solution, SOLUTION)
    values["inputs"] = _fields(sim.inputs, INPUTS)
    values["gait_amplitude"] = sim.gait.amplitude
    flow = sim.flow
    kinds = QUARTER_FLOW if sim.spec.numerics.lattice == "quarter" else FLOW
    flow_values = _fields(flow, kinds.keys() - {"wake", "history", "body"})
    flow_values["wake"] = _fields(flow.wake, WAKE)
    flow_values["history"] = [_fields(sol, SOLUTION) for sol in flow.history]
    flow_values["body"] = None if flow.body is None else _fields(flow.body, BODY)
    values["flow"] = flow_values
    return values


def dump(sim: Simulation | None, interface: str, extra: dict[str, Any]) -> bytes:
    """The state as bytes (module docstring); ``extra``: the caller's JSON-able values.

    StateError if the state holds a non-finite value (it could not be loaded) or a value of a kind
    LAYOUT does not allow.
    """
    arrays: list[np.ndarray] = []
    tree = None
    if sim is not None:
        kinds: dict[str, Kind] = {**SIMULATION, "flow": LAYOUT["flow"][sim.spec.numerics.lattice]}  # type: ignore[index]
        tree = {
            "spec": json.loads(sim.spec.canonical_json()),
            "frequency_ramp_periods": float(sim.frequency_ramp_periods),
            "state": _put(kinds, _simulation_values(sim), arrays, "state"),
        }
    table: list[dict[str, Any]] = []
    for a in arrays:
        if not np.isfinite(a).all():
            raise StateError(f"the state holds non-finite values (array {len(table)} of shape {a.shape})")
        table.append({"dtype": a.dtype.str, "shape": list(a.shape)})
    header = {
        "format": FORMAT_VERSION,
        "model_version": __version__,
        "interface": interface,
        "arrays": table,
        "extra": extra,
        "simulation": tree,
    }
    try:
        text = json.dumps(header, allow_nan=False, sort_keys=True, separators=(",", ":")).encode()
    except (TypeError, ValueError) as exc:
        raise StateError(f"the state cannot be written: {exc}") from exc
    return b"".join([MAGIC, len(text).to_bytes(8, "little"), text, *(a.tobytes() for a in arrays)])


def _put(kind: Kind, value: Any, arrays: list[np.ndarray], where: str) -> Any:
    """The JSON form of value, of this kind (arrays appended to ``arrays``, referred to by index)."""
    if isinstance(kind, dict):
        return {name: _put(k, value[name], arrays, f"{where}.{name}") for name, k in kind.items()}
    if isinstance(kind, Opt):
        return None if value is None else _put(kind.kind, value, arrays, where)
    if isinstance(kind, Seq):
        return [_put(kind.item, v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(kind, Tup):
        pairs = enumerate(zip(kind.items, value, strict=True))
        return [_put(k, v, arrays, f"{where}[{i}]") for i, (k, v) in pairs]
    if isinstance(kind, Arr):
        a = np.ascontiguousarray(value)
        a = a.astype(a.dtype.newbyteorder("<"), copy=False)
        if a.dtype.str != kind.dtype:
            raise StateError(f"{where}: dtype {a.dtype.str}, the layout has {kind.dtype}")
        arrays.append(a)
        return len(arrays) - 1
    if kind == FLOAT:
        if not math.isfinite(value):
            raise StateError(f"the state holds a non-finite value at {where}: {value}")
        return float(value)
    if kind == INT:
        return int(value)
    if kind == BOOL:
        return bool(value)
    return str(value)  # STR, Choice


# -- bytes -> Simulation ----------------------------------------------------------------------------
def load(blob: object, interface: str) -> tuple[Simulation | None, dict[str, Any]]:
    """The Simulation (None if none was stored) and the caller's ``extra`` from bytes ``dump`` wrote
    with the same interface; StateError, with the reason, for anything else. Runs no stored code:
    JSON and numpy.frombuffer only."""
    try:
        return _load(blob, interface)
    except StateError:
        raise
    except Exception as exc:  # a malformed value the checks did not name (deep nesting, say)
        raise StateError(f"malformed state ({type(exc).__name__}: {exc})") from None


def _load(blob: object, interface: str) -> tuple[Simulation | None, dict[str, Any]]:
    if not isinstance(blob, bytes | bytearray | memoryview):
        raise StateError(f"not a serialized state: a {type(blob).__name__}")
    data = memoryview(blob).cast("B")
    if bytes(data[: len(MAGIC)]) != MAGIC:
        raise StateError("not a flexswim state (its first bytes are not the format's magic)")
    start = len(MAGIC) + 8
    if len(data) < start:
        raise StateError(f"truncated: {len(data)} bytes, the header's length alone needs {start}")
    size = int.from_bytes(data[len(MAGIC) : start], "little")
    if size > min(MAX_HEADER, len(data) - start):
        raise StateError(f"truncated: the header says {size} bytes, {len(data) - start} follow")
    header = json.loads(bytes(data[start : start + size]).decode(), parse_constant=_no_constant)
    _check_finite(header, "header")
    if not isinstance(header, dict) or set(header) != HEADER_KEYS:
        raise StateError("not a flexswim state header (its keys differ)")
    if header["format"] != FORMAT_VERSION:
        raise StateError(f"format version {header['format']!r}; this model reads version {FORMAT_VERSION}")
    if header["model_version"] != __version__:
        raise StateError(f"written by model version {header['model_version']!r}; this is {__version__}")
    if header["interface"] != interface:
        theirs = str(header["interface"])[:16]
        raise StateError(f"written for another interface ({theirs}...; this FMU's is {interface[:16]}...)")
    arrays = _arrays(header["arrays"], data[start + size :])
    extra = header["extra"]
    if not isinstance(extra, dict):
        raise StateError("extra: not a JSON object")
    tree = header["simulation"]
    return (None if tree is None else _simulation(tree, arrays)), extra


def _no_constant(name: str) -> float:
    raise StateError(f"the header holds {name} (non-finite numbers are refused)")


def _check_finite(value: Any, where: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise StateError(f"{where}: non-finite number {value}")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, f"{where}[{i}]")


def _arrays(table: Any, payload: memoryview) -> list[np.ndarray]:
    """The arrays the header lists, read from payload (which they must fill exactly), copied."""
    if not isinstance(table, list):
        raise StateError("arrays: not a list")
    out, offset = [], 0
    for i, entry in enumerate(table):
        if not (isinstance(entry, dict) and set(entry) == {"dtype", "shape"}):
            raise StateError(f"array {i}: not a dtype and a shape")
        dtype, shape = entry["dtype"], entry["shape"]
        if dtype not in DTYPES:
            raise StateError(f"array {i}: dtype {dtype!r}; allowed: {', '.join(DTYPES)}")
        if not (isinstance(shape, list) and len(shape) <= 2 and all(_is_int(n) and n >= 0 for n in shape)):
            raise StateError(f"array {i}: shape {shape!r} is not one or two sizes >= 0")
        nbytes = math.prod(shape) * np.dtype(dtype).itemsize
        if offset + nbytes > len(payload):
            raise StateError(
                f"truncated: array {i} ends at byte {offset + nbytes}, the data at {len(payload)}"
            )
        a = np.frombuffer(payload, dtype=dtype, count=math.prod(shape), offset=offset).reshape(shape).copy()
        if not np.isfinite(a).all():
            raise StateError(f"array {i}: non-finite values")
        out.append(a)
        offset += nbytes
    if offset != len(payload):
        raise StateError(f"{len(payload) - offset} bytes after the last array the header lists")
    return out


def _is_int(value: Any) -> bool:
    return type(value) is int


class _Reader:
    """Decodes a tree against its kinds: every array used once, every shape as the layout says."""

    def __init__(self, arrays: list[np.ndarray], sizes: dict[str, int]):
        self.arrays, self.sizes, self.used = arrays, sizes, [False] * len(arrays)

    def get(self, kind: Kind, value: Any, where: str, sizes: dict[str, int]) -> Any:
        if isinstance(kind, dict):
            if not isinstance(value, dict) or set(value) != set(kind):
                have = sorted(value) if isinstance(value, dict) else type(value).__name__
                raise StateError(f"{where}: holds {have}, the layout has {sorted(kind)}")
            scope = dict(sizes)  # sizes first seen in this record are bound within it
            return {name: self.get(k, value[name], f"{where}.{name}", scope) for name, k in kind.items()}
        if isinstance(kind, Opt):
            return None if value is None else self.get(kind.kind, value, where, sizes)
        if isinstance(kind, Tup):
            if not isinstance(value, list) or len(value) != len(kind.items):
                raise StateError(f"{where}: not a list of {len(kind.items)} values")
            pairs = enumerate(zip(kind.items, value, strict=True))
            return tuple(self.get(k, x, f"{where}[{i}]", sizes) for i, (k, x) in pairs)
        if isinstance(kind, Seq):
            if not isinstance(value, list) or len(value) > kind.max_len:
                raise StateError(f"{where}: not a list of at most {kind.max_len} values")
            return [self.get(kind.item, x, f"{where}[{i}]", sizes) for i, x in enumerate(value)]
        if isinstance(kind, Arr):
            return self._array(kind, value, where, sizes)
        expected = {FLOAT: float, INT: int, BOOL: bool}.get(kind, str) if isinstance(kind, str) else str
        if type(value) is not expected:
            raise StateError(f"{where}: a {type(value).__name__}, the layout has a {expected.__name__}")
        if isinstance(kind, Choice) and value not in kind.values:
            raise StateError(f"{where}: {value!r}; allowed: {', '.join(kind.values)}")
        return value

    def _array(self, kind: Arr, value: Any, where: str, sizes: dict[str, int]) -> np.ndarray:
        if not _is_int(value) or not 0 <= value < len(self.arrays) or self.used[value]:
            raise StateError(f"{where}: {value!r} is not an unused array index")
        self.used[value] = True
        a = self.arrays[value]
        if a.dtype.str != kind.dtype or a.ndim != len(kind.shape):
            raise StateError(
                f"{where}: {a.dtype.str} of shape {a.shape}; the layout has {kind.dtype} {kind.shape}"
            )
        for dim, n in zip(kind.shape, a.shape, strict=True):
            want = sizes.setdefault(dim, n) if isinstance(dim, str) else dim
            if n != want:
                raise StateError(f"{where}: shape {a.shape}, the layout has {kind.shape} with {dim} = {want}")
        return a


def _simulation(tree: Any, arrays: list[np.ndarray]) -> Simulation:
    """A fresh Simulation of the stored spec, with the stored state assigned (StateError otherwise)."""
    if not isinstance(tree, dict) or set(tree) != {"spec", "frequency_ramp_periods", "state"}:
        raise StateError("simulation: not a spec, a frequency ramp and a state")
    try:
        spec = Spec.model_validate(tree["spec"])
        ramp = tree["frequency_ramp_periods"]
        if type(ramp) is not float or ramp < 0.0:
            raise StateError(f"frequency_ramp_periods: {ramp!r} is not a float >= 0")
        sim = Simulation(spec, frequency_ramp_periods=ramp)
    except ValidationError as exc:
        raise StateError(f"the stored spec is invalid: {exc.errors()[0]['msg']}") from None
    lattice = spec.numerics.lattice
    N = spec.numerics.panels
    sizes = {
        "N": N,
        "S": len(sim.flow.stations) if sim.flow.stations is not None else N + 1,
        "G": N if lattice == "quarter" else N + 1,
        "LAG": N + 3 if lattice == "quarter" else N,
        "T": MULTIPOLE_TERMS,
        "F": len(RECORD_FIELDS),
    }
    reader = _Reader(arrays, sizes)
    kinds: dict[str, Kind] = {**SIMULATION, "flow": LAYOUT["flow"][lattice]}  # type: ignore[index]
    v = reader.get(kinds, tree["state"], "state", sizes)
    if not all(reader.used):
        raise StateError(f"{reader.used.count(False)} arrays the state does not use")
    _assign(sim, v, lattice)
    return sim


def _assign(sim: Simulation, v: dict[str, Any], lattice: str) -> None:
    """Put the decoded values v into the fresh sim, after the checks the kernels rely on."""
    flow_v = v.pop("flow")
    wake = Wake(**flow_v.pop("wake"))
    W, K = wake.x.shape[0], wake.cluster_x.shape[0]
    if not (W >= 1 and 0 <= wake.n_clustered <= wake.first_active <= wake.n <= W):
        counts = f"n_clustered {wake.n_clustered}, first_active {wake.first_active}, n {wake.n}"
        raise StateError(f"wake: counts {counts} against {W} places")
    if wake.n_clustered != K * CLUSTER_SIZE or len(wake.attached_xi) > wake.n - wake.first_active:
        raise StateError("wake: its clusters or attached vortices disagree with its counts")
    history = [FlowSolution(**s) for s in flow_v.pop("history")]
    body = flow_v.pop("body")
    running = v["status"] != "ready"
    if running != bool(history) or running != (body is not None) or running != (v["solution"] is not None):
        raise StateError(f"status {v['status']!r} disagrees with the stored flow history")
    if lattice == "quarter" and (flow_v["_shed_from"].shape[0] < wake.n or flow_v["_lam"].shape[0] < running):
        raise StateError("flow: its shed-sheet history is shorter than its wake")
    if v["steps"] < 0 or (running and not sim.towed and not v["_motion"]):
        raise StateError("steps or motion history inconsistent with the status")
    flow = sim.flow
    flow.wake, flow.history = wake, history
    flow.body = None if body is None else BodyState(**body)
    for name, value in flow_v.items():
        setattr(flow, name, value)
    rec = v.pop("_rec")
    capacity = 1024
    while capacity < rec.shape[0]:
        capacity *= 2
    sim._rec = np.zeros((capacity, len(RECORD_FIELDS)))
    sim._rec[: rec.shape[0]] = rec
    sim._n_rec = rec.shape[0]
    sim.inputs = Inputs(**v.pop("inputs"))
    solution = v.pop("solution")
    sim.solution = None if solution is None else FlowSolution(**solution)
    sim.gait = sim.gait.with_amplitude(v.pop("gait_amplitude"))
    for name, value in v.items():
        setattr(sim, name, value)
