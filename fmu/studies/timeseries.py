"""Time series of one run: recording, and writing them as CSV or HDF5 (``simulate --timeseries``).

Columns (SERIES_COLUMNS, SI units, forces and power per unit span): ``t`` [s], ``U``, ``V`` [m/s]
(velocity of the reference point), ``x``, ``y`` [m] (its position), ``thrust`` [N/m] (hydrodynamic
force along +x, the swimming direction), ``lateral_force`` [N/m] (along +y), ``drag`` [N/m]
(parasitic drag, positive against forward motion), ``power`` [W/m] and ``moment`` [N.m/m] (the
hydrodynamic moment about the gait's moment point, nose-up positive: below).

Sampling: one row per recorded sample of the Simulation, that is the initial state at t = 0 (where
the forces and the power are 0: nothing has been solved with a history yet) and then one row after
every solver step (``numerics.steps_per_period`` per beat period). A run that started with the
steady-state runner's accelerated start (lowered axial mass, initial speed from linear theory, see
flexswim.fmu.model.steady) has that artificial start in its first rows.

Power. ``power`` is the hydrodynamic power the body spends on its deformation: the rate of work of
the pressure jump on the body against its shape velocities relative to the reference point,

    P = - int delta_p n . (v - (U, V)) ds        [W/m]

(delta_p n: the fluid's force on the body per length). Its period mean is the power the swimmer
must supply, the P of linear theory's energy balance P = U (T_p + S) + E (flexswim.fmu.model.linear):
the work of the force on the reference point's own motion, F . (U, V), is left out (it is exchanged
with the body's kinetic energy and the parasitic drag). The Simulation records it with every sample
(``Simulation.deformation_power``); its period mean is the result's ``power`` (docs/MODEL.md, section
3, "Power and efficiency").

Its accuracy: second order in 1/N on the quarter lattice (the default), where each part of the
lattice's pressure acts where its force does (QuarterFlow.deformation_power). Measured against linear
theory's P (towed wave, A* = 0.001, T/(2N)): +1.7, +0.46, +0.11, +0.014 % at 20, 40, 80, 160
elements (U = 1 m/s); +1.19, +0.28, +0.068, +0.017 % (U = 0.42 m/s). The node lattice's (each panel's
load times the velocity at its collocation point) is first order: +10.5, +5.7, +3.2 % at 20, 40, 80
panels (U = 0.42 m/s). At a finite amplitude the mean also carries its O(A*^2) departure from linear
theory (about +1.1 % at A* = 0.04, U = 0.4 m/s).

Moment. ``moment`` is the moment of the hydrodynamic loads about the gait's moment point (a wave
swimmer's reference point, its centre of mass by default; a heave/pitch plate's pivot, heaving with
it), counter-clockwise positive, i.e. nose-up (the head is at +x):

    M = int (r - r_p) x delta_p n ds        [N.m/m]

plus, with numerics.leading_edge_suction, the suction's moment at the head (as ``thrust`` and
``lateral_force`` include it). On the quarter lattice each part of the pressure acts where its force
does, with the potential jump's lever arm integrated exactly (QuarterFlow.pressure_moment): second
order in 1/N for the amplitude (towed heaving plate against Theodorsen: docs/MODEL.md, "Moment"); on
the node lattice each panel's load at its midpoint.

Files, by the extension of the path (:func:`format_of`):

- CSV (``.csv``): a first line ``# flexswim timeseries | units: t [s], U [m/s], ... | sampling: ... |
  spec: {JSON}`` (one line; the spec JSON has no line breaks), then the column names
  ``t,U,V,x,y,thrust,lateral_force,drag,power,moment`` and one row per sample, every number written with
  17 significant digits (``%.17g``), so it reads back to the same float64 as the HDF5 holds. No
  sidecar file: one run, one file. Read with ``numpy.loadtxt(path, delimiter=",", skiprows=2)``,
  ``pandas.read_csv(path, comment="#")`` or :func:`read_timeseries`.
- HDF5 (``.h5``, ``.hdf5``; h5py): one float64 dataset per column at the root, each with attributes
  ``unit`` and ``description``; root attributes ``spec`` (the JSON), ``version``, ``sampling`` and
  ``power``; group ``wake``: the last wake snapshot, datasets ``x``, ``y`` [m] and ``gamma``
  [m^2/s] (every shed vortex, oldest first, counter-clockwise positive), attributes ``t`` [s] and
  ``frozen`` (how many of the oldest vortices are frozen, beyond the wake cutoff); group ``body``:
  datasets ``x``, ``y`` [m] of the lattice's stations on the spine at that instant, head to tail:
  the N + 1 panel nodes on the node lattice; the head, each element's quarter point (its vortex)
  and three-quarter point (its collocation point), and the tail (2 N + 2) on the quarter lattice.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

# (name, unit, description), in column order.
SERIES_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("t", "s", "time"),
    ("U", "m/s", "forward (x) velocity of the reference point"),
    ("V", "m/s", "lateral (y) velocity of the reference point"),
    ("x", "m", "x position of the reference point"),
    ("y", "m", "y position of the reference point"),
    ("thrust", "N/m", "hydrodynamic force along +x (the swimming direction)"),
    ("lateral_force", "N/m", "hydrodynamic force along +y"),
    ("drag", "N/m", "parasitic drag, positive against forward motion"),
    ("power", "W/m", "hydrodynamic power of the body's deformation, - int delta_p n . (v - (U, V)) ds"),
    (
        "moment",
        "N.m/m",
        "hydrodynamic moment about the gait's moment point (a plate's pivot, a wave swimmer's reference "
        "point), nose-up positive, int (r - r_p) x delta_p n ds",
    ),
)
COLUMNS = tuple(c[0] for c in SERIES_COLUMNS)
UNITS = {name: unit for name, unit, _ in SERIES_COLUMNS}
FORMATS = {".csv": "csv", ".h5": "hdf5", ".hdf5": "hdf5"}
SAMPLING = "one row per recorded sample: the initial state at t = 0, then one after every solver step"
POWER_NOTE = (
    "power: rate of work of the pressure loads against the body's shape velocities relative to "
    "the reference point (what the swimmer supplies)"
)
CSV_MAGIC = "# flexswim timeseries"


class TimeseriesFormatError(ValueError):
    """A time-series file name whose extension is none of FORMATS."""


def format_of(path: str | Path) -> str:
    """The format, "csv" or "hdf5", of path by its extension (any case); TimeseriesFormatError otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise TimeseriesFormatError(
            f"{path}: unknown time-series format {suffix or '(no extension)'!r}; "
            f"allowed: {', '.join(FORMATS)} (CSV or HDF5)"
        )
    return FORMATS[suffix]


# -- recording ---------------------------------------------------------------------------------------
def series_from_simulation(sim: Any) -> dict[str, np.ndarray]:
    """The time series of a Simulation, {column: float64 array} in COLUMNS order (one entry per
    recorded sample, see the module docstring)."""
    rec = sim.records()
    return {name: np.array(rec[name], dtype=float) for name in COLUMNS}


def wake_snapshot(sim: Any) -> dict[str, Any]:
    """The last wake and body of a Simulation: {"t": s, "frozen": count, "x", "y": m, "gamma": m^2/s
    (every vortex, oldest first), "body_x", "body_y": m (the lattice's stations on the spine)}."""
    w = sim.flow.wake
    body = sim.flow.body  # None before the first step (a run interrupted at once): no stations
    return {
        "t": float(sim.t),
        "frozen": int(w.first_active),
        "x": np.array(w.x[: w.n], dtype=float),
        "y": np.array(w.y[: w.n], dtype=float),
        "gamma": np.array(w.gamma[: w.n], dtype=float),
        "body_x": np.array(body.x if body is not None else (), dtype=float),
        "body_y": np.array(body.y if body is not None else (), dtype=float),
    }


# -- writing -----------------------------------------------------------------------------------------
def _spec_json(spec: Any) -> str:
    doc = spec.model_dump(mode="json") if hasattr(spec, "model_dump") else spec
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _check(series: dict[str, np.ndarray]) -> int:
    missing = [c for c in COLUMNS if c not in series]
    if missing:
        raise ValueError(f"time series lacks the columns {missing}")
    lengths = {len(series[c]) for c in COLUMNS}
    if len(lengths) != 1:
        raise ValueError(f"time-series columns differ in length: {sorted(lengths)}")
    return lengths.pop()


def csv_header(spec: Any) -> str:
    """The first line of the CSV (without its line break): units, sampling, power note, spec JSON."""
    units = ", ".join(f"{name} [{unit}]" for name, unit, _ in SERIES_COLUMNS)
    return f"{CSV_MAGIC} | units: {units} | sampling: {SAMPLING} | {POWER_NOTE} | spec: {_spec_json(spec)}"


def _write_csv(fh: io.TextIOBase, series: dict[str, np.ndarray], spec: Any) -> None:
    _check(series)
    fh.write(csv_header(spec) + "\n")
    fh.write(",".join(COLUMNS) + "\n")
    table = np.column_stack([np.asarray(series[c], dtype=float) for c in COLUMNS])
    np.savetxt(fh, table, fmt="%.17g", delimiter=",")


# HDF5 datasets of the series are gzip-compressed (lossless; any HDF5 reader decodes gzip).
COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True}


def _write_hdf5(target: Any, series: dict[str, np.ndarray], spec: Any, wake: dict | None) -> None:
    import h5py
    from flexswim.fmu.model import __version__

    _check(series)
    with h5py.File(target, "w") as f:
        f.attrs["spec"] = _spec_json(spec)
        f.attrs["version"] = __version__
        f.attrs["sampling"] = SAMPLING
        f.attrs["power"] = POWER_NOTE
        f.attrs["columns"] = ",".join(COLUMNS)
        for name, unit, description in SERIES_COLUMNS:
            d = f.create_dataset(name, data=np.asarray(series[name], dtype=float), **COMPRESSION)
            d.attrs["unit"], d.attrs["description"] = unit, description
        if wake is not None:
            g = f.create_group("wake")
            g.attrs["t"], g.attrs["frozen"] = wake["t"], wake["frozen"]
            g.attrs["description"] = (
                "last wake snapshot: every shed vortex, oldest first; the first `frozen` are frozen"
            )
            for name, unit in (("x", "m"), ("y", "m"), ("gamma", "m2/s")):
                g.create_dataset(name, data=wake[name]).attrs["unit"] = unit
            b = f.create_group("body")
            for name in ("x", "y"):
                b.create_dataset(name, data=wake[f"body_{name}"]).attrs["unit"] = "m"


def write_timeseries(
    path: str | Path, series: dict[str, np.ndarray], spec: Any, wake: dict | None = None
) -> Path:
    """Write ``series`` (COLUMNS -> arrays) to path, CSV or HDF5 by its extension (see the module
    docstring); ``spec``: the Spec (or its JSON dict) stored with it; ``wake``: a :func:`wake_snapshot`
    (HDF5 only; a CSV holds the columns alone). TimeseriesFormatError for another extension."""
    path = Path(path)
    fmt = format_of(path)
    if fmt == "csv":
        with path.open("w", newline="") as fh:
            _write_csv(fh, series, spec)
    else:
        _write_hdf5(path, series, spec, wake)
    return path


def timeseries_bytes(series: dict[str, np.ndarray], spec: Any, fmt: str, wake: dict | None = None) -> bytes:
    """The file content write_timeseries would write, in memory: ``fmt`` "csv" (UTF-8) or "hdf5"
    (for a service's download route)."""
    if fmt == "csv":
        buf = io.StringIO(newline="")
        _write_csv(buf, series, spec)
        return buf.getvalue().encode()
    if fmt == "hdf5":
        bio = io.BytesIO()
        _write_hdf5(bio, series, spec, wake)
        return bio.getvalue()
    raise TimeseriesFormatError(f"unknown time-series format {fmt!r}; allowed: csv, hdf5")


def read_timeseries(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """(series, spec dict) of a file written by write_timeseries (CSV or HDF5, by its extension)."""
    path = Path(path)
    if format_of(path) == "csv":
        with path.open() as fh:
            header = fh.readline()
            names = fh.readline().strip().split(",")
            table = np.loadtxt(fh, delimiter=",", ndmin=2)
        if not header.startswith(CSV_MAGIC) or " | spec: " not in header:
            raise ValueError(f"{path}: not a flexswim time-series CSV (first line {header[:40]!r})")
        spec = json.loads(header.split(" | spec: ", 1)[1])
        return {n: table[:, i] for i, n in enumerate(names)}, spec
    series, spec, _wake = _read_hdf5(path)
    return series, spec


def _read_hdf5(source: Any) -> tuple[dict[str, np.ndarray], dict, dict | None]:
    """(series, spec dict, wake or None) of an HDF5 file written by :func:`_write_hdf5` (a path or a
    binary file object)."""
    import h5py

    with h5py.File(source, "r") as f:
        series = {n: f[n][()] for n in COLUMNS if n in f}
        spec = json.loads(f.attrs["spec"])
        wake = None
        if "wake" in f:
            g, b = f["wake"], f["body"]
            wake = {"t": float(g.attrs["t"]), "frozen": int(g.attrs["frozen"])}
            wake |= {k: g[k][()] for k in ("x", "y", "gamma")}
            wake |= {f"body_{k}": b[k][()] for k in ("x", "y")}
    return series, spec, wake


def read_hdf5_bytes(data: bytes) -> tuple[dict[str, np.ndarray], dict, dict | None]:
    """(series, spec dict, wake or None) of HDF5 bytes from :func:`timeseries_bytes` (the service
    keeps a simulation job's series so)."""
    return _read_hdf5(io.BytesIO(data))


def hdf5_to_csv(data: bytes) -> bytes:
    """The CSV form of HDF5 time-series bytes: the same numbers, header and spec."""
    series, spec, _wake = read_hdf5_bytes(data)
    return timeseries_bytes(series, spec, "csv")
