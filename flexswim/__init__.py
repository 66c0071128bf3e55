"""flexswim: the hydrodynamics of self-propelled undulating swimmers (a 2D unsteady panel method).

The library's face, for a script or a notebook::

    import flexswim
    r = flexswim.simulate(amplitude=0.2, cp=0.01)      # keyword options named as the CLI's
    print(r.St, r.Re, r.U, r.converged)                # the steady state (units: r.units)
    r.timeseries                                       # pandas DataFrame, one row per solver step
    r.plot("run.png")                                  # speed transient and the last wake

    s = flexswim.sweep("vortex-drag", quick=True)      # a preset, a sweep file or a list of specs
    s.cases, s.fit["p"]                                # a DataFrame of the cases; the fits
    flexswim.build_fmu("Swimmer.fmu", fmi=2)           # the co-simulation FMU
    with flexswim.Client("http://127.0.0.1:8000") as c: ...   # a running `flexswim serve`

Names: :data:`__version__`; :func:`simulate` -> :class:`Result`; :func:`sweep` -> :class:`SweepResult`;
:func:`fit`; :func:`build_fmu`; :class:`Spec` (the one parameter schema); :class:`Client`. They are
loaded on first use (``import flexswim`` itself is quick and compiles nothing). The model core, the
studies, the FMU face, the service and the clients are the subpackages ``flexswim.fmu``,
``flexswim.service`` and ``flexswim.clients``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from flexswim.fmu.model import __version__

if TYPE_CHECKING:
    from flexswim.clients.client import Client
    from flexswim.fmu.model.schema import Spec

    from .api import Result, SweepResult, build_fmu, fit, simulate, sweep

__all__ = ["Client", "Result", "Spec", "SweepResult", "__version__", "build_fmu", "fit", "simulate", "sweep"]

# name -> (module, attribute): what the module-level __getattr__ (PEP 562) imports on first use.
_LAZY = {
    "simulate": ("flexswim.api", "simulate"),
    "sweep": ("flexswim.api", "sweep"),
    "fit": ("flexswim.api", "fit"),
    "build_fmu": ("flexswim.api", "build_fmu"),
    "Result": ("flexswim.api", "Result"),
    "SweepResult": ("flexswim.api", "SweepResult"),
    "Spec": ("flexswim.fmu.model.schema", "Spec"),
    "Client": ("flexswim.clients.client", "Client"),
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'flexswim' has no attribute {name!r}")
    import importlib

    module, attribute = _LAZY[name]
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
