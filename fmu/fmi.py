"""Build the swimmer's FMI 2.0 co-simulation FMU (``Swimmer.fmu``) with pythonfmu.

The FMU runs in the host's Python interpreter and imports the slave module
(:mod:`fmu.flexswim_swimmer_fmu`) from its resources. The whole ``fmu`` package is bundled there too,
so a host whose Python has numpy, scipy, numba and pydantic can run it; a host with flexswim installed
works as well (whichever ``fmu`` package the interpreter imports first is used).
Builds are not reproducible: pythonfmu writes a fresh GUID and date each time.
"""

from __future__ import annotations

from pathlib import Path

import fmu

SLAVE_MODULE = "flexswim_swimmer_fmu"
MODEL_NAME = "Swimmer"


def build_fmu(out: str | Path = ".") -> Path:
    """Build ``Swimmer.fmu`` and return its path.

    out: a folder (the FMU is written there as Swimmer.fmu) or a file name ending in .fmu.
    The FMU can get/set and serialize its state and takes any communication step size.
    """
    from pythonfmu import FmuBuilder

    out = Path(out)
    if out.suffix != ".fmu":
        out = out / f"{MODEL_NAME}.fmu"
    out.parent.mkdir(parents=True, exist_ok=True)
    package = Path(fmu.__file__).resolve().parent
    path = FmuBuilder.build_FMU(
        package / f"{SLAVE_MODULE}.py",
        dest=out,
        project_files=[package],  # the script's own folder: bundled as resources/fmu
        canGetAndSetFMUstate=True,
        canSerializeFMUstate=True,
    )
    return Path(path)
