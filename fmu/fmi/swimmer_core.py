"""The FMU face of the model, shared by the FMI 2.0 and FMI 3.0 slaves (no pythonfmu in here).

It loads the model core (the copy bundled in the FMU, or the installed one), declares the FMU's
variables from the schema, and holds the co-simulation logic as a mixin (:class:`SwimmerLogic`):
exact communication steps (the solver keeps its dt; outputs interpolated at the communication
point), ramped inputs, period means, refusals with a reason. Inside a built FMU this file lies in
the resources beside the slave and is loaded under a private name (see the slaves).

Gaits. The fixed string parameter ``gait`` (a structural parameter: it chooses which variables the
model uses) selects the schema's gait: ``"wave"`` (the default) or ``"heave_pitch"``, a rigid plate
of chord ``length``. Each gait's variables are those its schema model has (``GAITS``):
- wave: inputs ``amplitude`` [m] and ``frequency`` [Hz]; parameters ``wavelength``, ``epsilon``;
- heave_pitch: inputs ``heave`` [m] (h0, ramped like the wave's amplitude) and ``frequency`` [Hz];
  parameters ``pitch`` [deg], ``phase`` [deg] and ``pivot`` [1].
Heave and frequency are continuous inputs because the model's Simulation takes them between steps
(``set_inputs``: the gait's amplitude input, here h0, and the frequency, both ramped so that the
plate's motion stays smooth); the pitch amplitude, phase and pivot are fixed parameters because
the Simulation has no input or ramp for them (a jump in pitch would make the plate jump).
The other gait's variables have no effect, so a value other than their start value is refused:
at initialisation (fmiError, "invalid parameter") and, for an input, at the next doStep
(fmiError, "input rejected"), the reason naming the variable and the gait's own variables. The
outputs are the same for both gaits; St and Sw use the tail's peak-to-peak excursion A (the
wave's amplitude, the plate's trailing-edge excursion), as the model's results do.

Power. ``power`` [W/m] is the model's ``power`` record (the deformation power the body spends,
docs/MODEL.md "Power and efficiency") interpolated at the communication point like the other
instantaneous outputs; ``power_mean`` is its mean over the last beat period, computed as
``thrust_mean`` is. From ``U_mean``, ``thrust_mean`` and ``power_mean``, the model's one definition
(``results.power_fields``) gives ``power_coefficient`` = P / (0.5 rho U^3 L) [1],
``cost_of_transport`` = P / (M U) [J/(kg.m)] and, towed, ``froude_efficiency`` = U T / P [1]. Where
power_fields leaves a field undefined the output is 0, as St is 0 while U_mean = 0: the power
coefficient and the cost of transport unless U_mean > 0, the Froude efficiency unless
power_mean > 0, and the Froude efficiency always in free mode (a free swimmer's mean thrust
balances its drag). All are 0 before the first step.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import json
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any, get_args

import numpy as np
from pydantic import ValidationError

# The model core: inside a built FMU, the copy bundled beside this module (resources/flexswim_model),
# loaded under a private name so that the FMU runs the code it was built with, whatever the host has
# imported; outside an FMU (building it, tests), the installed flexswim.fmu.model.
BUNDLED_MODEL = "flexswim_model"


def cache_root() -> Path:
    """Per-user folder where the bundled model core is installed once per content (and numba caches).

    $FLEXSWIM_CACHE_DIR if set, else $XDG_CACHE_HOME/flexswim, else ~/.cache/flexswim.
    """
    if os.environ.get("FLEXSWIM_CACHE_DIR"):
        return Path(os.environ["FLEXSWIM_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "flexswim"


def _content_hash(folder: Path) -> str:
    """SHA-256 (first 16 hex digits) over the relative paths and bytes of the folder's .py files."""
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*.py")):
        digest.update(path.relative_to(folder).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def _stable_copy(bundled: Path, key: str) -> Path:
    """The bundled core copied to cache_root()/fmu-model/KEY (once; atomic), or the bundle itself.

    numba's on-disk cache is keyed by the source file's path: the host extracts the FMU to a new
    temporary folder each time, so kernels compiled there would never be reused. Loaded from a
    stable per-content folder, they compile once per machine and load from the cache afterwards.
    FLEXSWIM_FMU_STABLE_COPY=0 in the host's environment turns this off (each process then compiles).
    """
    if os.environ.get("FLEXSWIM_FMU_STABLE_COPY", "1") == "0":
        return bundled
    target = cache_root() / "fmu-model" / key / BUNDLED_MODEL
    try:
        if not (target / "__init__.py").is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=target.parent))
            shutil.copytree(bundled, tmp / BUNDLED_MODEL, ignore=shutil.ignore_patterns("__pycache__"))
            try:
                os.replace(tmp / BUNDLED_MODEL, target)  # atomic; a concurrent host may have won
            except OSError:
                pass
            shutil.rmtree(tmp, ignore_errors=True)
        if _content_hash(target) == key:
            return target
    except OSError:  # read-only home, full disk: run from the bundle (recompiles each process)
        pass
    return bundled


def _model_package() -> str:
    """The import name of the model core this slave uses (loading the bundled copy if there is one)."""
    bundled = Path(__file__).resolve().parent / BUNDLED_MODEL
    if not (bundled / "__init__.py").is_file():
        return "flexswim.fmu.model"
    key = _content_hash(bundled)
    # One private name per content: two FMUs of different builds in one host stay apart.
    name = "_flexswim_fmu_model_" + key
    if name not in sys.modules:
        folder = _stable_copy(bundled, key)
        spec = importlib.util.spec_from_file_location(
            name, folder / "__init__.py", submodule_search_locations=[str(folder)]
        )
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return name


MODEL_PACKAGE = _model_package()
MODEL_VERSION: str = importlib.import_module(MODEL_PACKAGE).__version__
_schema = importlib.import_module(f"{MODEL_PACKAGE}.schema")
_simulation = importlib.import_module(f"{MODEL_PACKAGE}.simulation")
_judge = importlib.import_module(f"{MODEL_PACKAGE}.judge")
_snapshot = importlib.import_module(f"{MODEL_PACKAGE}.snapshot")
_gaits = importlib.import_module(f"{MODEL_PACKAGE}.gaits")
_results = importlib.import_module(f"{MODEL_PACKAGE}.results")
Body, Drag, Fluid, Numerics = _schema.Body, _schema.Drag, _schema.Fluid, _schema.Numerics
Spec, TowedMotion, WaveGait = _schema.Spec, _schema.TowedMotion, _schema.WaveGait
HeavePitchGait = _schema.HeavePitchGait
MAX_A_STAR, MAX_HEAVE_OVER_CHORD = _schema.MAX_A_STAR, _schema.MAX_HEAVE_OVER_CHORD
format_validation_error = _schema.format_validation_error
Simulation, SimulationFailed = _simulation.Simulation, _simulation.SimulationFailed
SteadyJudge, MIN_PERIODS = _judge.SteadyJudge, _judge.MIN_PERIODS
StateError = _snapshot.StateError
power_fields = _results.power_fields

# FMU variable -> (spec section, schema model, schema field). The FMU's names, units, start values,
# bounds and descriptions are read from these fields. A variable of the gait section belongs to the
# gaits whose schema model has its field (frequency: both; see GAITS).
INPUTS = {
    "amplitude": ("gait", WaveGait, "amplitude"),
    "frequency": ("gait", WaveGait, "frequency"),
    "cp": ("drag", Drag, "cp"),
    "alpha": ("drag", Drag, "alpha"),
    "heave": ("gait", HeavePitchGait, "heave"),
}
PARAMETERS = {
    "length": ("body", Body, "length"),
    "mass": ("body", Body, "mass"),
    "density": ("fluid", Fluid, "density"),
    "viscosity": ("fluid", Fluid, "viscosity"),
    "epsilon": ("gait", WaveGait, "epsilon"),
    "wavelength": ("gait", WaveGait, "wavelength"),
    "panels": ("numerics", Numerics, "panels"),
    "steps_per_period": ("numerics", Numerics, "steps_per_period"),
    "towed_speed": ("motion", TowedMotion, "speed"),
    "pitch": ("gait", HeavePitchGait, "pitch"),
    "phase": ("gait", HeavePitchGait, "phase"),
    "pivot": ("gait", HeavePitchGait, "pivot"),
}
# The gaits the structural parameter ``gait`` selects: name -> (schema model, the FMU input that is
# the model's amplitude input: Simulation.set_inputs(amplitude=...) is a wave's A, a plate's h0).
GAITS = {"wave": (WaveGait, "amplitude"), "heave_pitch": (HeavePitchGait, "heave")}
MOTION_MODES = ("free", "towed")
LATTICES: tuple[str, ...] = get_args(Numerics.model_fields["lattice"].annotation)
# The string parameters: name -> (allowed values, default, description).
CHOICES: dict[str, tuple[tuple[str, ...], str, str | None]] = {
    "motion": (MOTION_MODES, "free", "motion mode: 'free' (self-propelled) or 'towed' at towed_speed"),
    "lattice": (
        LATTICES,
        Numerics.model_fields["lattice"].default,
        Numerics.model_fields["lattice"].description,
    ),
    "gait": (
        tuple(GAITS),
        "wave",
        "gait: 'wave' (travelling wave: amplitude, frequency, wavelength, epsilon) or 'heave_pitch' "
        "(rigid plate: heave, frequency, pitch, phase, pivot); the other gait's variables must keep "
        "their start values",
    ),
}
FIXED = (*PARAMETERS, *CHOICES)


def gaits_of(name: str) -> tuple[str, ...]:
    """The gaits that use the FMU variable ``name`` (all of them for a variable outside the gait)."""
    section, _model, field = {**INPUTS, **PARAMETERS}.get(name, ("", None, ""))
    if section != "gait":
        return tuple(GAITS)
    return tuple(g for g, (model, _a) in GAITS.items() if field in model.model_fields)


def start_value(name: str) -> Any:
    """The start value of an input or parameter: its schema default (wavelength: 0, the schema's
    null, one body length)."""
    if name == "wavelength":
        return 0.0
    if name in CHOICES:
        return CHOICES[name][1]
    _section, model, field = {**INPUTS, **PARAMETERS}[name]
    return model.model_fields[field].default


@functools.lru_cache(maxsize=64)
def plate_tail_excursion(length: float, heave: float, pitch: float, phase: float, pivot: float) -> float:
    """Peak-to-peak excursion (m) of a heaving and pitching plate's trailing edge (angles in
    degrees): the A of St = f A / U and Sw for this gait, as the model's results define it (the
    trailing edge's shape does not depend on the lattice's stations, so one panel will do)."""
    plate = _gaits.RigidPlate(length, heave, math.radians(pitch), math.radians(phase), pivot, 1)
    return plate.tail_excursion()


# Outputs are results, not schema fields: (unit, description). Instantaneous values are those of
# the solution interpolated to the communication point; means are over the last beat period 1/f.
INSTANTANEOUS = {
    "thrust": ("N/m", "instantaneous hydrodynamic (pressure) force along +x; 0 before the first step"),
    "lateral_force": ("N/m", "instantaneous hydrodynamic force along +y; 0 before the first step"),
    "drag": ("N/m", "instantaneous parasitic drag magnitude, opposing forward motion"),
    "U": ("m/s", "instantaneous forward velocity of the centre of mass"),
    "V": ("m/s", "instantaneous lateral velocity of the centre of mass"),
    "x": ("m", "position of the centre of mass along x"),
    "y": ("m", "position of the centre of mass along y"),
    "power": (
        "W/m",
        "instantaneous power the body spends on its deformation (the model's power record); 0 before "
        "the first step",
    ),
}
OUTPUTS = {
    **INSTANTANEOUS,
    "U_mean": ("m/s", "forward speed averaged over the last beat period (x(t) - x(t - 1/f)) f"),
    "thrust_mean": ("N/m", "thrust averaged over the last beat period"),
    "power_mean": ("W/m", "power averaged over the last beat period"),
    "power_coefficient": (
        "1",
        "power coefficient power_mean / (0.5 rho U_mean^3 L) (0 unless U_mean > 0, where it is undefined)",
    ),
    "cost_of_transport": (
        "J/(kg.m)",
        "cost of transport power_mean / (M U_mean), M the mass per span (0 unless U_mean > 0)",
    ),
    "froude_efficiency": (
        "1",
        "towed: Froude efficiency U_mean thrust_mean / power_mean (0 unless power_mean > 0); 0 in "
        "free mode, where the mean thrust balances the drag",
    ),
    "St": (
        "1",
        "Strouhal number f A / |U_mean| (0 while U_mean = 0, where it is undefined); A is the tail's "
        "peak-to-peak excursion: the wave's amplitude, the plate's trailing-edge excursion",
    ),
    "Re": ("1", "Reynolds number |U_mean| L / nu"),
    "Sw": ("1", "swimming number 2 pi f A L / nu (A as in St)"),
    "residual": (
        "1",
        "estimated relative distance of U_mean from its steady value (1 until 3 periods have run)",
    ),
    "steady": (
        "1",
        "1 once the steady-state runner's judge would stop: residual < 1e-3 (numerics.tolerance) at the "
        "ends of the last 3 of 5 periods, all after the wake reached its cutoff; else 0",
    ),
}

# SI base-unit exponents of every unit the FMU uses (UnitDefinitions of the model description).
BASE_UNITS = {
    "m": {"m": 1},
    "Hz": {"s": -1},
    "N/m": {"kg": 1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "kg/m": {"kg": 1, "m": -1},
    "kg/m3": {"kg": 1, "m": -3},
    "m2/s": {"m": 2, "s": -1},
    "deg": {"rad": 1, "factor": math.pi / 180.0},
    "W/m": {"kg": 1, "m": 1, "s": -3},
    "J/(kg.m)": {"m": 1, "s": -2},
    "1": {},
}

# The outputs from power_mean through the model's power_fields (0 where it leaves one undefined).
POWER_FIELDS = ("power_coefficient", "cost_of_transport", "froude_efficiency")
FREQUENCY_RAMP_PERIODS = 1.0  # a new frequency input is reached over this many (new) beat periods
# A saved state's values besides the variables and the Simulation: name -> kind.
SLAVE_STATE = {"start_time": "real", "t_comm": "real", "targets": "inputs", "initialized": "boolean"}
VALUE_TYPES = {"real": float, "integer": int, "string": str, "boolean": bool, "inputs": dict}


class FMUError(RuntimeError):
    """A refused parameter or input; the slave reports it to the host with the reason in the log."""


def keep_alive_through_pythonfmu_cleanup(slave: Any) -> None:
    """Add one reference to the three objects pythonfmu releases when a call raises.

    The C wrapper of pythonfmu 0.7 (and of pythonfmu3 0.3), on a Python exception, logs it, returns
    fmi2Fatal (fmi3Fatal) and releases the instance, its class and its log queue, but keeps the
    pointers and releases them again in fmi2FreeInstance: the second release frees live objects and
    the host crashes later (at a garbage collection or at exit). One extra reference per raise
    balances that second release. Every FMI entry point of the slave is guarded (:func:`guard_entry`),
    so no exception, expected or not, leaves the slave unbalanced.
    """
    import ctypes

    for obj in (slave, type(slave), slave.log_queue):
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


# The slave methods pythonfmu (FMI 2.0) and pythonfmu3 (FMI 3.0) call on the instance. The static
# state (de)serialisers are called on the class: an exception there cannot be balanced (no instance),
# so they only pass bytes through and cannot raise (the state is encoded and checked on the instance).
ENTRY_POINTS = (
    "setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
    "terminate", "reset", "get_real", "get_integer", "get_boolean", "get_string", "set_real",
    "set_integer", "set_boolean", "set_string", "get_float64", "get_int32", "get_int64",
    "get_uint64", "set_float64", "set_int32", "set_int64", "set_uint64", "_get_fmu_state",
    "_set_fmu_state",
)  # fmt: skip


def guard_entry(method):
    """Wrap an FMI entry point: an exception leaves it logged (with its reason) and balanced.

    An FMUError was logged when it was raised; any other exception (a defect, or an exception class
    the model core did not expect) is logged here as an internal error naming the call. Either way
    the references pythonfmu will release once too often are added (once per exception, however
    many guarded calls it passes through) and the exception goes on to pythonfmu, which makes the
    call fail with a fatal status. The FMU's status front (status_shim.c, status_shim3.c) turns that
    into fmi2Error/fmi3Error, since an error was logged and the instance is intact.
    """

    @functools.wraps(method)
    def guarded(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except BaseException as exc:
            if not getattr(exc, "_flexswim_balanced", False):
                if not isinstance(exc, FMUError):
                    self.report(f"internal error in {method.__name__}: {type(exc).__name__}: {exc}")
                keep_alive_through_pythonfmu_cleanup(self)
                exc._flexswim_balanced = True
            raise

    guarded._flexswim_guarded = True
    return guarded


def _bounds(info) -> tuple[float | None, float | None]:
    # Inclusive bounds only: FMI's min/max are inclusive, an exclusive 'gt' is left to validation.
    lo = hi = None
    for m in info.metadata:
        lo = getattr(m, "ge", None) if getattr(m, "ge", None) is not None else lo
        hi = getattr(m, "le", None) if getattr(m, "le", None) is not None else hi
    return lo, hi


def _unit(info) -> str:
    return (info.json_schema_extra or {}).get("unit", "1")


def _spec_paths() -> dict[str, str]:
    """Spec path (as in validation messages) -> FMU variable name."""
    paths = {f"{section}.{field}": name for name, (section, _m, field) in {**INPUTS, **PARAMETERS}.items()}
    return {**paths, "numerics.lattice": "lattice", "gait.type": "gait"}


def _lagrange(t: np.ndarray, v: np.ndarray, at: float) -> float:
    """Value at ``at`` of the polynomial through the points (t, v) (at most 4: cubic)."""
    total = 0.0
    for i in range(len(t)):
        w = 1.0
        for j in range(len(t)):
            if j != i:
                w *= (at - t[j]) / (t[i] - t[j])
        total += w * v[i]
    return float(total)


def interpolate(t: np.ndarray, v: np.ndarray, at: float) -> float:
    """The record v(t) at time ``at`` (t[0] <= at <= t[-1]): cubic through the 4 records ending at
    the first one at or after ``at``, so the value does not depend on how far the run has gone."""
    k = int(np.searchsorted(t, at - 1e-12 * max(1.0, abs(at))))
    k = min(k, len(t) - 1)
    if abs(t[k] - at) <= 1e-12 * max(1.0, abs(at)):
        return float(v[k])
    j0 = max(0, k - 3)
    return _lagrange(t[j0 : k + 1], v[j0 : k + 1], at)


def window_mean(t: np.ndarray, v: np.ndarray, a: float, b: float) -> float:
    """Mean over [a, b] of the piecewise-linear interpolant of the record v(t) (trapezoidal rule)."""
    i, j = int(np.searchsorted(t, a, side="right")), int(np.searchsorted(t, b, side="left"))
    ts = np.concatenate(([a], t[i:j], [b]))
    vs = np.concatenate(([np.interp(a, t, v)], v[i:j], [np.interp(b, t, v)]))
    return float(np.sum(0.5 * (vs[1:] + vs[:-1]) * np.diff(ts)) / (b - a))


class SwimmerLogic:
    """Co-simulation logic of the swimmer; mixed into a pythonfmu slave (FMI 2.0 or 3.0).

    The slave provides ``log``, ``instance_name``, ``ERROR`` and ``OK`` (its statuses) and the
    variable attributes (inputs, parameters, outputs, named as in INPUTS, PARAMETERS and OUTPUTS).
    """

    ERROR: Any = None
    OK: Any = None

    def init_values(self) -> None:
        """Every variable's start value, and the hidden state (before any variable is registered)."""
        self.sim: Simulation | None = None
        self.start_time = 0.0
        self.t_comm = 0.0  # model time of the last communication point (s from start_time)
        self.targets: dict[str, float] = {}  # input values last passed on to the model
        self.initialized = False
        for name in (*INPUTS, *PARAMETERS, *CHOICES):
            setattr(self, name, start_value(name))
        for name in OUTPUTS:
            setattr(self, name, 0.0)
        self.residual = 1.0  # not known yet
        self.update_numbers_before_initialisation()

    @staticmethod
    def variables() -> list[dict]:
        """The FMU's variables, in order: name, kind (real, integer, string), causality (input,
        parameter, output), unit, min, max, description."""
        out = []
        for name, (_s, model, field) in {**INPUTS, **PARAMETERS}.items():
            info = model.model_fields[field]
            lo, hi = _bounds(info)
            desc = info.description
            if name == "wavelength":
                desc += " (0 here)"
                lo = 0.0
            if name in ("amplitude", "heave"):
                # The real limit is a ratio to the length (A* = amplitude / length <= 0.5), which FMI
                # cannot state; checked at initialisation and at every change.
                hi = None
                ratio = MAX_A_STAR if name == "amplitude" else MAX_HEAVE_OVER_CHORD
                desc += f"; {name} / length at most {ratio:g}"
            if len(gaits_of(name)) == 1:
                desc += f" (gait = {gaits_of(name)[0]!r} only)"
            kind = "integer" if info.annotation is int else "real"
            causality = "input" if name in INPUTS else "parameter"
            out.append(
                dict(
                    name=name,
                    kind=kind,
                    causality=causality,
                    unit=_unit(info),
                    min=lo,
                    max=hi,
                    description=desc,
                )
            )
        for name, (_allowed, _default, desc) in CHOICES.items():
            out.append(
                dict(
                    name=name,
                    kind="string",
                    causality="parameter",
                    unit=None,
                    min=None,
                    max=None,
                    description=desc,
                )
            )
        for name, (unit, desc) in OUTPUTS.items():
            out.append(
                dict(
                    name=name,
                    kind="real",
                    causality="output",
                    unit=unit,
                    min=None,
                    max=None,
                    description=desc,
                )
            )
        return out

    def __init_subclass__(cls, **kwargs: Any) -> None:
        # Guard every FMI entry point of every slave class: its own overrides and the pythonfmu
        # methods it inherits (wrapped once, at the first SwimmerLogic class that inherits them).
        super().__init_subclass__(**kwargs)
        for name in ENTRY_POINTS:
            method = getattr(cls, name, None)
            if callable(method) and (name in cls.__dict__ or not getattr(method, "_flexswim_guarded", False)):
                setattr(cls, name, guard_entry(method))

    def report(self, message: str) -> None:
        """Log an error: to the FMU log (status error) and to stderr (seen without debug logging)."""
        self.log(message, self.ERROR)
        print(f"Swimmer FMU {self.instance_name!r}: {message}", file=sys.stderr, flush=True)

    def fail(self, message: str) -> None:
        """Refuse the current call (FMUError) with the reason reported."""
        self.report(message)
        raise FMUError(message)

    # -- life cycle ----------------------------------------------------------------------------------
    def spec(self) -> Spec:
        """The Spec of the current parameters and inputs, with the variables of the chosen gait
        (pydantic ValidationError if invalid)."""
        data: dict[str, dict] = {"gait": {"type": self.gait}}
        for name, (section, _m, field) in {**INPUTS, **PARAMETERS}.items():
            if section != "motion" and self.gait in gaits_of(name):
                data.setdefault(section, {})[field] = getattr(self, name)
        if data["gait"].get("wavelength") == 0.0:
            data["gait"]["wavelength"] = None
        data["numerics"]["lattice"] = self.lattice
        data["motion"] = {"type": self.motion}
        if self.motion == "towed":
            data["motion"]["speed"] = self.towed_speed
        return Spec.model_validate(data)

    def initialize(self) -> None:
        """Build the Simulation from the parameters and inputs (FMUError if they are invalid)."""
        self.sim = None
        for name, (allowed, _default, _desc) in CHOICES.items():
            if getattr(self, name) not in allowed:
                self.fail(
                    f"invalid parameter: {name} = {getattr(self, name)!r}: allowed values are "
                    + " and ".join(repr(v) for v in allowed)
                )
        self._refuse_unused([*INPUTS, *PARAMETERS], "invalid parameter")
        try:
            self.sim = Simulation(self.spec(), frequency_ramp_periods=FREQUENCY_RAMP_PERIODS)
        except ValidationError as exc:
            self.fail(f"invalid parameter: {self._names(format_validation_error(exc))}")
        self.targets = {k: getattr(self, k) for k in INPUTS}
        self.t_comm, self.initialized = 0.0, True
        self._update_outputs()
        # Status ok: the host sees it only with debug logging on.
        self.log(
            f"initialised: {self.panels} panels, solver step dt = {self.sim.dt:.6g} s "
            f"({self.steps_per_period} per beat period), gait {self.gait}, motion {self.motion}",
            self.OK,
        )

    @staticmethod
    def _names(message: str) -> str:
        # Validation messages name spec paths (numerics.panels); the FMU user knows the variables.
        for path, name in _spec_paths().items():
            message = message.replace(path, name)
        return message

    def advance_to(self, current_time: float, step_size: float) -> None:
        """Advance from the communication point current_time by step_size (s).

        The solver keeps its own step dt: it steps until it reaches or passes the communication
        point, and the outputs are interpolated there (cubic in time), so the solution does not
        depend on the communication step. Inputs changed at a communication point act from the
        solver's next step (at most dt later).
        """
        sim = self.sim
        if sim is None:
            self.fail("doStep before a successful initialisation")
        if sim.status == "failed":
            self.fail(f"the simulation failed earlier: {sim.failure}")
        if not step_size >= 0.0:
            self.fail(f"communication step {step_size} s: must be >= 0")
        t_model = current_time - self.start_time
        if abs(t_model - self.t_comm) > 1e-9 * max(1.0, abs(self.t_comm)):
            self.fail(
                f"doStep at t = {current_time:.12g} s but the FMU is at "
                f"t = {self.t_comm + self.start_time:.12g} s"
            )
        self._take_inputs()
        end = self.t_comm + step_size
        try:
            while sim.t < end - 1e-9 * sim.dt:
                sim.step()
        except SimulationFailed as exc:
            self.fail(f"step from t = {current_time:.12g} s failed: {exc}")
        self.t_comm = end
        self._update_outputs()

    def _take_inputs(self) -> None:
        """Pass changed inputs to the model (validated on the whole spec; the model ramps them).
        The input that is the gait's amplitude (a wave's amplitude, a plate's heave) is the model's
        amplitude input; the other gait's inputs are refused unless at their start values."""
        self._refuse_unused(list(INPUTS), "input rejected")
        changes = {k: getattr(self, k) for k in INPUTS if getattr(self, k) != self.targets[k]}
        if not changes:
            return
        amplitude = GAITS[self.gait][1]
        model = {("amplitude" if k == amplitude else k): v for k, v in changes.items()}
        try:
            self.sim.set_inputs(**model)
        except (ValidationError, KeyError) as exc:
            self.fail(f"input rejected: {self._names(format_validation_error(exc))}")
        self.targets.update(changes)

    def _refuse_unused(self, names: list[str], what: str) -> None:
        """Refuse (FMUError) if a variable of the other gait does not hold its start value: it would
        have no effect, which a host that set it would not expect."""
        unused = [n for n in names if self.gait not in gaits_of(n) and getattr(self, n) != start_value(n)]
        if unused:
            used = ", ".join(n for n in (*INPUTS, *PARAMETERS) if gaits_of(n) == (self.gait,))
            self.fail(
                f"{what}: "
                + ", ".join(f"{n} = {getattr(self, n)!r}" for n in unused)
                + f": not a variable of gait = {self.gait!r} (its own are {used} and frequency), so "
                + (
                    "it must keep its start value "
                    if len(unused) == 1
                    else "they must keep their start values "
                )
                + ", ".join(f"{start_value(n)!r}" for n in unused)
            )

    # -- outputs -------------------------------------------------------------------------------------
    def _update_outputs(self) -> None:
        sim = self.sim
        if sim.status == "ready":  # before the first step: the initial state, no flow solution yet
            self.thrust = self.lateral_force = self.drag = self.thrust_mean = 0.0
            self.power = self.power_mean = 0.0
            self.U, self.V = (float(v) for v in sim.velocity)
            self.x, self.y = (float(v) for v in sim.position)
            self.U_mean, self.residual, self.steady = self.U, 1.0, 0.0
            self._update_numbers(
                self._excursion(sim.amplitude_at(sim.t)[0]), sim.inputs.frequency, self.U_mean
            )
            self._update_power()
            return
        rec = sim.records()
        t, tc = rec["t"], self.t_comm
        for name in INSTANTANEOUS:
            setattr(self, name, interpolate(t, rec[name], tc))
        f = sim.frequency_at(tc)
        T = 1.0 / f
        a = max(tc - T, 0.0)
        if tc > 0.0:
            self.U_mean = (self.x - interpolate(t, rec["x"], a)) / (tc - a)
            self.thrust_mean = window_mean(t, rec["thrust"], a, tc)
            self.power_mean = window_mean(t, rec["power"], a, tc)
        self._judge(rec, tc, T)
        self._update_numbers(self._excursion(sim.amplitude_at(tc)[0]), f, self.U_mean)
        self._update_power()

    def _update_power(self) -> None:
        """power_coefficient, cost_of_transport and froude_efficiency from U_mean, thrust_mean and
        power_mean by the model's one definition (results.power_fields); 0 where it gives none."""
        fields = power_fields(self.sim.spec, self.U_mean, self.thrust_mean, self.power_mean)
        for name in POWER_FIELDS:
            value = fields.get(name)
            setattr(self, name, 0.0 if value is None else float(value))

    def _judge(self, rec: dict[str, np.ndarray], tc: float, T: float) -> None:
        """``residual`` and ``steady`` from the steady-state runner's judge, fed with the period means
        of U over the last MIN_PERIODS whole periods ending at tc (as many as have run; a period
        counts as settled once the wake had reached its cutoff when it began): residual 1 and steady
        0 until three periods have run."""
        if tc < 3.0 * T * (1.0 - 1e-12):
            self.residual, self.steady = 1.0, 0.0
            return
        t, sim = rec["t"], self.sim
        n = min(MIN_PERIODS, int(tc / T * (1.0 + 1e-12)))
        # Positions at the period ends, oldest first; the last is the interpolated x at tc.
        xs = [interpolate(t, rec["x"], tc - k * T) for k in range(n, 0, -1)] + [self.x]
        judge = SteadyJudge(sim.spec.numerics.tolerance)
        for k in range(n):
            start = tc - (n - k) * T
            i = int(np.searchsorted(t, start))
            u = rec["U"][i:] if k == n - 1 else rec["U"][i : int(np.searchsorted(t, start + T, "right"))]
            settled = sim.settled_at is not None and start >= sim.settled_at
            judge.add_mean((xs[k + 1] - xs[k]) / T, 0.5 * float(u.max() - u.min()), settled)
        self.residual = judge.residual
        self.steady = 1.0 if judge.steady else 0.0

    def _excursion(self, amplitude: float) -> float:
        """The tail's peak-to-peak excursion (m) at this amplitude input (m): a wave's A itself, a
        plate's trailing-edge excursion at heave h0 = amplitude and the pitch parameters."""
        if self.gait != "heave_pitch":
            return amplitude
        return plate_tail_excursion(self.length, amplitude, self.pitch, self.phase, self.pivot)

    def update_numbers_before_initialisation(self) -> None:
        """St, Re, Sw from the parameters and inputs set so far (U_mean = 0)."""
        amplitude = getattr(self, GAITS.get(self.gait, GAITS["wave"])[1])
        try:
            excursion = self._excursion(amplitude)
        except (ValueError, ArithmeticError):  # parameters not valid yet: refused at initialisation
            excursion = amplitude
        self._update_numbers(excursion, self.frequency, 0.0)

    def _update_numbers(self, amplitude: float, frequency: float, U_mean: float) -> None:
        """St, Re, Sw from the tail's peak-to-peak excursion ``amplitude`` (m)."""
        L, nu = self.length, self.viscosity
        self.St = frequency * amplitude / abs(U_mean) if U_mean != 0.0 else 0.0
        self.Re = abs(U_mean) * L / nu
        self.Sw = 2.0 * math.pi * frequency * amplitude * L / nu

    def refuse_fixed(self, names: list[str]) -> None:
        """Refuse a change of fixed parameters once initialised (FMUError)."""
        if self.initialized and names:
            self.fail(f"{', '.join(sorted(names))}: fixed parameters cannot change after initialisation")

    def _refuse_fixed(self, vrs: list[int]) -> None:
        self.refuse_fixed([self.fixed_refs[vr] for vr in vrs if vr in self.fixed_refs])

    # -- FMU state: the registered variables, the slave's own values and the whole Simulation, as
    # bytes in the model's typed format (snapshot.py: JSON and raw arrays; loading runs no stored
    # code). pythonfmu's and pythonfmu3's state hooks have the same names.
    def _get_fmu_state(self) -> bytes:
        """The state as bytes (the deserialiser and SetFMUstate take the same); refused (fmiError)
        if it holds a non-finite value, which could not be restored."""
        kinds = self._variable_kinds()
        extra = {
            "variables": {
                var.name: VALUE_TYPES[kinds[var.name]](getattr(self, var.name)) for var in self.vars.values()
            },
            "slave": {
                "start_time": float(self.start_time),
                "t_comm": float(self.t_comm),
                "targets": {k: float(v) for k, v in self.targets.items()},
                "initialized": bool(self.initialized),
            },
        }
        try:
            return _snapshot.dump(self.sim, self.state_interface(), extra)
        except StateError as exc:
            self.fail(f"the FMU state cannot be saved: {exc}")

    def _set_fmu_state(self, state: object) -> None:
        """Restore a state from _get_fmu_state or the deserialiser, all checked before anything
        changes: a refusal (fmiError, the reason logged) leaves the instance as it was."""
        try:
            sim, extra = _snapshot.load(state, self.state_interface())
            values, slave = self._checked_extra(extra)
            if slave["initialized"] != (sim is not None):
                raise StateError("initialised without a simulation, or the reverse")
        except StateError as exc:
            self.fail(f"FMU state refused: {exc}")
        for name, value in values.items():
            setattr(self, name, value)
        self.sim, self.start_time, self.t_comm = sim, slave["start_time"], slave["t_comm"]
        self.targets, self.initialized = dict(slave["targets"]), slave["initialized"]

    @staticmethod
    def _fmu_state_to_bytes(state: object) -> bytes:
        # The state is already bytes (_get_fmu_state). Called on the class: it must never raise.
        return state if isinstance(state, bytes) else b""

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> bytes:
        # Called on the class, where an exception cannot be balanced: no parsing here. The bytes
        # are checked in _set_fmu_state, on the instance, where a refusal is an fmiError.
        return state

    def _variable_kinds(self) -> dict[str, str]:
        """Kind (real, integer, string) of every registered variable (FMI 3.0's time: real)."""
        kinds = {v["name"]: v["kind"] for v in self.variables()}
        return {var.name: kinds.get(var.name, "real") for var in self.vars.values()}

    def state_interface(self) -> str:
        """SHA-256 of what a saved state must match: the FMU's variables, the spec's schema and the
        state's layout (snapshot.LAYOUT). Two builds of one model version share it; FMI 2.0 and 3.0
        do not (3.0 has ``time``)."""
        cls = type(self)
        if "_state_interface_hash" not in cls.__dict__:
            kinds = self._variable_kinds()
            described = {
                "variables": [
                    [var.name, kinds[var.name], getattr(var.causality, "name", str(var.causality))]
                    for var in self.vars.values()
                ],
                "spec": Spec.model_json_schema(),
                "layout": _snapshot.layout_description(),
                "slave": SLAVE_STATE,
            }
            text = json.dumps(described, sort_keys=True)
            cls._state_interface_hash = hashlib.sha256(text.encode()).hexdigest()
        return cls._state_interface_hash

    def _checked_extra(self, extra: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        """The variables' values and the slave's own from a loaded state (StateError if any is
        missing, unknown or of another type)."""
        if set(extra) != {"variables", "slave"}:
            raise StateError(f"holds {sorted(extra)}, not the variables and the slave's values")
        values, slave = extra["variables"], extra["slave"]
        kinds = self._variable_kinds()
        if not isinstance(values, dict) or set(values) != set(kinds):
            raise StateError("its variables are not this FMU's")
        for name, value in values.items():
            if type(value) is not VALUE_TYPES[kinds[name]]:
                raise StateError(f"variable {name}: a {type(value).__name__}, the FMU has a {kinds[name]}")
        if not isinstance(slave, dict) or set(slave) != set(SLAVE_STATE):
            raise StateError("the slave's values are not this FMU's")
        for name, kind in SLAVE_STATE.items():
            if type(slave[name]) is not VALUE_TYPES[kind]:
                raise StateError(f"{name}: a {type(slave[name]).__name__}, the FMU has a {kind}")
        targets = slave["targets"]
        if set(targets) != set(INPUTS) or any(type(v) is not float for v in targets.values()):
            raise StateError("targets: not one real per input")
        return values, slave
