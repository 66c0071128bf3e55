"""FMI 3.0 co-simulation slave of the swimmer (pythonfmu3 0.3): the same variables as the FMI 2.0 one.

Built by :func:`..build.build_fmu` with ``fmi=3``. The logic is the FMI 2.0 slave's
(``swimmer_core.SwimmerLogic``, bundled as ``flexswim_swimmer_core.py``): exact communication
steps, ramped inputs, period means, the gaits (``gait``: wave or heave_pitch). The status
behaviour is the FMI 2.0 FMU's: a refused input or a numerical failure makes ``fmi3DoStep`` return
fmi3Error (pythonfmu3 passes a step status through); an invalid parameter, a fixed parameter set
after initialisation or a refused state fails the call with fmi3Error through the FMU's status
front (``status_shim3.c``: pythonfmu3 alone reports any Python refusal outside a step as
fmi3Fatal); the reason is logged at status error whatever the host's debug-logging setting and
printed to stderr, and the instance stays usable. The independent variable is ``time`` [s]. The
FMU state is the FMI 2.0 slave's typed format (``snapshot.py``, no pickle); a state this FMU did
not write is refused in fmi3SetFMUState and the instance stays as it was.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu3 import (
    DefaultExperiment,
    Float64,
    Fmi3Causality,
    Fmi3Initial,
    Fmi3Slave,
    Fmi3Variability,
    Int32,
    String,
)
from pythonfmu3.enums import Fmi3Status
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.unit import Unit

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
FIXED, FMUError = core.FIXED, core.FMUError


class _Bounded:
    """min and max attributes written into a pythonfmu3 variable's XML (it writes none)."""

    @staticmethod
    def _text(value) -> str:
        return f"{value:.16g}"

    def __init__(self, name: str, min=None, max=None, **kw):
        super().__init__(name, **kw)
        self.min, self.max = min, max

    def to_xml(self) -> Element:
        node = super().to_xml()
        for key in ("min", "max"):
            if getattr(self, key) is not None:
                node.set(key, self._text(getattr(self, key)))
        return node


class BoundedFloat64(_Bounded, Float64):
    """pythonfmu3's Float64 plus min and max."""


class BoundedInt32(_Bounded, Int32):
    """pythonfmu3's Int32 plus min and max."""

    @staticmethod
    def _text(value) -> str:
        return str(int(value))


class Swimmer(core.SwimmerLogic, Fmi3Slave):
    """Self-propelled (or towed) flexible swimmer, 2D unsteady panel method."""

    ERROR = Fmi3Status.error
    OK = Fmi3Status.ok

    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)
        self.author = "flexswim"
        self.version = core.MODEL_VERSION  # the model description's version: the model core's
        self.description = "Self-propelled flexible swimmer: 2D unsteady panel method with a free vortex wake"
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.25)
        self.init_values()  # every value first: registering a variable reads its start value
        self.time = 0.0
        self.register_units(
            [Unit(name, **exponents) for name, exponents in core.BASE_UNITS.items()] + [Unit("s", s=1)]
        )
        self.register_variable(
            Float64(
                "time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous, unit="s"
            )
        )
        for v in self.variables():
            if v["causality"] == "input":
                kw = dict(causality=Fmi3Causality.input, variability=Fmi3Variability.continuous)
            elif v["causality"] == "parameter":
                kw = dict(causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed)
            else:
                kw = dict(
                    causality=Fmi3Causality.output,
                    variability=Fmi3Variability.continuous,
                    initial=Fmi3Initial.exact,
                )
            if v["kind"] == "integer":
                var = BoundedInt32(v["name"], min=v["min"], max=v["max"], description=v["description"], **kw)
            elif v["kind"] == "string":
                var = String(v["name"], description=v["description"], **kw)
            else:
                unit = v["unit"] if v["unit"] != "1" else None
                var = BoundedFloat64(
                    v["name"], unit=unit, min=v["min"], max=v["max"], description=v["description"], **kw
                )
            self.register_variable(var)
        self.fixed_refs = {vr: var.name for vr, var in self.vars.items() if var.name in FIXED}

    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        self._refuse_fixed(vrs)
        super().set_float64(vrs, values)

    def set_int32(self, vrs: list[int], values: list[int]) -> None:
        self._refuse_fixed(vrs)
        super().set_int32(vrs, values)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self._refuse_fixed(vrs)
        super().set_string(vrs, values)

    def get_float64(self, vrs: list[int]) -> list[float]:
        if not self.initialized:  # Sw, St, Re follow the parameters set so far
            self.update_numbers_before_initialisation()
        return super().get_float64(vrs)

    def setup_experiment(self, start_time: float):
        self.start_time = start_time

    def exit_initialization_mode(self):
        self.initialize()

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        try:
            self.advance_to(current_time, step_size)
        except FMUError:
            return Fmi3StepResult(status=Fmi3Status.error)
        self.time = current_time + step_size
        return Fmi3StepResult()
