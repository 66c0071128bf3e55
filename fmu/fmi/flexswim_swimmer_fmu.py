"""FMI 2.0 co-simulation slave of the swimmer (pythonfmu 0.7): the FMU face of the model's ``Simulation``.

Built by :func:`..build.build_fmu`. The module name is unique on purpose: two FMUs with the same slave
module name in one process silently share the first one's code. The logic it shares with the FMI
3.0 slave (model loading, variables, stepping, outputs) is in ``swimmer_core``, bundled beside it in
the FMU as ``flexswim_swimmer_core.py`` and loaded under a private name.

Variables (names, units, start values, bounds and descriptions come from the model's schema):
inputs ``amplitude`` [m], ``frequency`` [Hz], ``cp`` [1], ``alpha`` [1], ``heave`` [m], changed
between steps (a new frequency or amplitude is reached along a half-cosine ramp over one beat period);
fixed parameters ``length``, ``mass``, ``density``, ``viscosity``, ``epsilon``, ``wavelength``
(0 = one body length), ``panels``, ``steps_per_period``, ``motion`` ("free" or "towed"),
``towed_speed``, ``lattice``, ``gait`` ("wave" or "heave_pitch") and the plate's ``pitch``,
``phase`` [deg] and ``pivot``; a gait uses its own variables only (``swimmer_core``'s docstring:
amplitude, wavelength and epsilon for the wave, heave, pitch, phase and pivot for the plate; the
other gait's must keep their start values); outputs: instantaneous ``thrust``, ``lateral_force``,
``drag`` [N/m], ``U``, ``V`` [m/s], ``x``, ``y`` [m], ``power`` [W/m] interpolated to the
communication point; over the last beat period ``U_mean`` [m/s], ``thrust_mean`` [N/m],
``power_mean`` [W/m] and from them St = f A / |U_mean|, Re = |U_mean| L / nu, Sw = 2 pi f A L / nu
(A the tail's peak-to-peak excursion), ``power_coefficient``, ``cost_of_transport`` [J/(kg.m)] and
``froude_efficiency`` (towed; 0 in free mode and wherever the model's ``power_fields`` leaves one
undefined: ``swimmer_core``'s docstring); ``residual`` and ``steady`` (0/1).

Errors: an invalid parameter, an invalid input, a numerical failure or a fixed parameter set after
initialisation fails the call with fmi2Error and the reason in the log (status error, whatever the
host's debug-logging setting) and on stderr; the instance stays usable and the host survives (see
``swimmer_core.guard_entry``). An unexpected exception is reported the same way, as an internal
error naming the call. pythonfmu 0.7 itself can only return fmi2Fatal for a Python exception; the
FMU's binary is a status front over it (``status_shim.c``, compiled by ``build.build_fmu``).
The FMU state (get/set and serialize) holds the whole Simulation, so a restored FMU replays exactly.
It is bytes in a versioned, typed format that cannot run code (``flexswim_model/snapshot.py``: a JSON
header and raw arrays); a state this FMU did not write is refused in fmi2SetFMUstate with fmi2Error
and the reason logged, and the instance stays as it was.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu import (
    DefaultExperiment,
    Fmi2Causality,
    Fmi2Initial,
    Fmi2Variability,
    Integer,
    Real,
    String,
)
from pythonfmu import Fmi2Slave as PythonFmuSlave
from pythonfmu.enums import Fmi2Status

BUNDLED_CORE = "flexswim_swimmer_core.py"


def load_core():
    """The shared slave logic: the copy bundled beside this module (private name), else the installed one."""
    bundled = Path(__file__).resolve().parent / BUNDLED_CORE
    if not bundled.is_file():
        return importlib.import_module("flexswim.fmu.fmi.swimmer_core")
    name = "_flexswim_fmu_core_" + hashlib.sha256(bundled.read_bytes()).hexdigest()[:16]
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, bundled)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


core = load_core()
BUNDLED_MODEL, MODEL_PACKAGE = core.BUNDLED_MODEL, core.MODEL_PACKAGE
INPUTS, PARAMETERS, OUTPUTS, FIXED = core.INPUTS, core.PARAMETERS, core.OUTPUTS, core.FIXED
BASE_UNITS, FMUError = core.BASE_UNITS, core.FMUError
Simulation, Spec, interpolate = core.Simulation, core.Spec, core.interpolate


class UnitReal(Real):
    """pythonfmu's Real plus the unit, min and max attributes (pythonfmu 0.7 writes none of them)."""

    def __init__(
        self, name: str, unit: str | None = None, min: float | None = None, max: float | None = None, **kw
    ):
        super().__init__(name, **kw)
        self.unit, self.min, self.max = unit, min, max

    def to_xml(self) -> Element:
        node = super().to_xml()
        real = node.find("Real")
        for key in ("unit", "min", "max"):
            value = getattr(self, key)
            if value is not None:
                real.set(key, value if isinstance(value, str) else f"{value:.16g}")
        return node


class BoundedInteger(Integer):
    """pythonfmu's Integer plus min and max."""

    def __init__(self, name: str, min: int | None = None, max: int | None = None, **kw):
        super().__init__(name, **kw)
        self.min, self.max = min, max

    def to_xml(self) -> Element:
        node = super().to_xml()
        integer = node.find("Integer")
        for key in ("min", "max"):
            if getattr(self, key) is not None:
                integer.set(key, str(int(getattr(self, key))))
        return node


class Fmi2Slave(core.SwimmerLogic, PythonFmuSlave):
    """pythonfmu's slave with the swimmer's logic (pythonfmu finds the slave class by the text
    "class NAME(Fmi2Slave):" in this file, hence the name)."""


class Swimmer(Fmi2Slave):
    """Self-propelled (or towed) flexible swimmer, 2D unsteady panel method."""

    author = "flexswim"
    version = core.MODEL_VERSION  # the model description's version: the model core's
    description = "Self-propelled flexible swimmer: 2D unsteady panel method with a free vortex wake"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.25)
    ERROR = Fmi2Status.error
    OK = Fmi2Status.ok

    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)
        self.init_values()  # every value first: registering a variable reads its start value
        for v in self.variables():
            if v["causality"] == "input":
                kw = dict(causality=Fmi2Causality.input, variability=Fmi2Variability.continuous)
            elif v["causality"] == "parameter":
                kw = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            else:  # pythonfmu writes no InitialUnknowns: outputs declare initial = exact
                kw = dict(
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous,
                    initial=Fmi2Initial.exact,
                )
            if v["kind"] == "integer":
                var = BoundedInteger(
                    v["name"], min=v["min"], max=v["max"], description=v["description"], **kw
                )
            elif v["kind"] == "string":
                var = String(v["name"], description=v["description"], **kw)
            else:
                var = UnitReal(
                    v["name"], unit=v["unit"], min=v["min"], max=v["max"], description=v["description"], **kw
                )
            self.register_variable(var)
        self.fixed_refs = {vr: var.name for vr, var in self.vars.items() if var.name in FIXED}

    # -- model description --------------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        root = super().to_xml(model_options or {})
        units = Element("UnitDefinitions")
        for unit, exponents in BASE_UNITS.items():
            u = Element("Unit", {"name": unit})
            u.append(Element("BaseUnit", {k: str(v) for k, v in exponents.items()}))
            units.append(u)
        # FMI 2.0 order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
        position = [child.tag for child in root].index("CoSimulation") + 1
        root.insert(position, units)
        return root

    # Every FMI entry point is guarded (SwimmerLogic): a refusal is logged, fmi2Error, host survives.
    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._refuse_fixed(vrs)
        super().set_real(vrs, values)

    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        self._refuse_fixed(vrs)
        super().set_integer(vrs, values)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self._refuse_fixed(vrs)
        super().set_string(vrs, values)

    def get_real(self, vrs: list[int]) -> list[float]:
        if not self.initialized:  # Sw, St, Re follow the parameters set so far
            self.update_numbers_before_initialisation()
        return super().get_real(vrs)

    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None):
        self.start_time = start_time

    def exit_initialization_mode(self):
        self.initialize()

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.advance_to(current_time, step_size)
        return True
