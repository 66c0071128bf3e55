"""Build the swimmer's co-simulation FMU (``Swimmer.fmu``): FMI 2.0 with pythonfmu, 3.0 with pythonfmu3.

The FMU runs in the host's Python interpreter and imports the slave module (``flexswim_swimmer_fmu``
for FMI 2.0, ``flexswim_swimmer_fmu3`` for FMI 3.0) from its resources. Beside it lie the logic both
slaves share (``flexswim_swimmer_core.py``) and a copy of the model core (``resources/flexswim_model``:
schema, gaits, solver, simulation, steady state); the slave loads both under private module names,
so the FMU always runs the code it was built with, whatever flexswim (or other ``fmu``/``model``
package) the host has imported. The model core is copied once per machine to a stable
per-content folder (``swimmer_core.cache_root``), so numba compiles its kernels once, not in every
process (FLEXSWIM_FMU_STABLE_COPY=0 in the host's environment turns the copy off).
The host's Python needs numpy, scipy, numba, pydantic and pythonfmu (FMI 2.0) or pythonfmu3 (FMI
3.0). The studies (sweeps, fits, figures) are not bundled.

Reproducible builds: two builds of the same sources with the same pythonfmu and compiler are
byte-identical. pythonfmu writes a fresh GUID (FMI 3.0: instantiationToken) and the current date
into the model description and the files' times into the archive; the build replaces the GUID by
one derived from the model version and the model description without GUID and date
(:func:`fmu_guid`), the date by $SOURCE_DATE_EPOCH if set, else 1980-01-01 (the archive's earliest),
and rewrites the archive with its entries sorted, that one time stamp and fixed permissions
(:func:`make_reproducible`), stored uncompressed as pythonfmu stores them (a deflated archive would
also depend on the machine's zlib). The status front is the package's prebuilt binary, the same
on every machine whatever its compiler; where it is compiled instead, the same source with the same
compiler gives the same bytes (it is compiled in its own folder, so no path enters it).

Status fronts (``status_shim.c`` for FMI 2.0, ``status_shim3.c`` for FMI 3.0): pythonfmu 0.7's
and pythonfmu3 0.3's wrappers report every refusal as fmiFatal, and filter error messages by the
host's debug-logging setting (pythonfmu) or its categories (pythonfmu3). A small C library, the
front, becomes the FMU's Linux x86-64 binary, with the wrapper beside it as ``Swimmer.pythonfmu.so``:
a refusal is then fmiError with its reason logged whatever the host's debug-logging setting, and
the wrapper's exit-time release of freed memory (pythonfmu issue 229) is mended. The FMI 3.0
front's forwarding functions are generated from the FMI 3.0 header pythonfmu3 ships
(``status_shim3.py``). The package carries both fronts prebuilt for Linux x86-64 (glibc), and the
build uses them when they were compiled from these sources, so no compiler is needed and the FMU's
bytes do not depend on the machine's; otherwise it compiles the front with ``$CC`` (else ``cc``) on
a Linux x86-64 machine (``fronts.py``). With neither, the build warns and ships the wrapper's binary
alone (refusals stay fmiFatal, reasons still go to stderr). The other platforms' binaries the
wrappers carry (Windows x86-64) are theirs alone, with no front.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import stat
import sys
import tempfile
import time
import uuid
import warnings
import zipfile
from pathlib import Path

from flexswim.fmu import model

from . import fronts, swimmer_core
from .fronts import compile_status_shim  # noqa: F401  (the build's compile step, used by the tests)

MODEL_NAME = "Swimmer"
BUNDLED_MODEL = swimmer_core.BUNDLED_MODEL
BUNDLED_CORE = "flexswim_swimmer_core.py"
SLAVES = {2: "flexswim_swimmer_fmu.py", 3: "flexswim_swimmer_fmu3.py"}
# get/set and serialize the FMU state: the capability flags as each standard spells them.
STATE_OPTIONS = {
    2: ("canGetAndSetFMUstate", "canSerializeFMUstate"),
    3: ("canGetAndSetFMUState", "canSerializeFMUState"),
}


def build_fmu(out: str | Path = ".", fmi: int = 2) -> Path:
    """Build ``Swimmer.fmu`` and return its path.

    out: a folder (the FMU is written there as Swimmer.fmu) or a file name ending in .fmu.
    fmi: the FMI version, 2 (pythonfmu) or 3 (pythonfmu3); both carry the same variables.
    The FMU can get/set and serialize its state and takes any communication step size.
    """
    if fmi not in SLAVES:
        raise ValueError(f"fmi = {fmi!r}: allowed values are 2 and 3")
    if fmi == 2:
        from pythonfmu import FmuBuilder
    else:
        from pythonfmu3 import FmuBuilder

    out = Path(out)
    if out.suffix != ".fmu":
        out = out / f"{MODEL_NAME}.fmu"
    out.parent.mkdir(parents=True, exist_ok=True)
    here = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory(prefix="flexswim-fmu-") as tmp:
        # The model core under the folder name the slave looks for; compiled caches left out.
        core = Path(tmp) / BUNDLED_MODEL
        shutil.copytree(
            Path(model.__file__).resolve().parent, core, ignore=shutil.ignore_patterns("__pycache__", "*.pyc")
        )
        logic = Path(tmp) / BUNDLED_CORE
        shutil.copy2(here / "swimmer_core.py", logic)
        built = Path(tmp) / "built"  # pythonfmu3 takes a folder, pythonfmu a file name: both land here
        built.mkdir()
        before = set(sys.modules)
        path = FmuBuilder.build_FMU(
            here / SLAVES[fmi],
            dest=built if fmi == 3 else built / f"{MODEL_NAME}.fmu",
            project_files=[core, logic],  # resources/flexswim_model, resources/flexswim_swimmer_core.py
            **{STATE_OPTIONS[fmi][0]: True, STATE_OPTIONS[fmi][1]: True},
            # pythonfmu3 0.3 writes this flag from the last common option's value (false) unless
            # given; pythonfmu writes it true.
            **({"canHandleVariableCommunicationStepSize": True} if fmi == 3 else {}),
        )
        # The builder imports the slave script under its top-level name to read its variables; left in
        # sys.modules, that copy (not the FMU's bundled one) would serve an FMU loaded later by this
        # process, since an FMU's slave module is found by name.
        for name in set(sys.modules) - before:
            if name.startswith(("flexswim_swimmer_fmu", "flexswim_swimmer_core")):
                del sys.modules[name]
        _front_with_status_shim(Path(path), Path(tmp), fmi=fmi)
        make_reproducible(Path(path))
        shutil.move(path, out)
    return out


# uuid5 namespace of the Swimmer FMU's GUIDs (any fixed UUID: this one is uuid5(NAMESPACE_DNS, ...)).
GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_DNS, "fmu.flexswim")
IDENTITY = re.compile(rb'\b(guid|instantiationToken|generationDateAndTime)="[^"]*"')
ZIP_EPOCH = 315532800  # 1980-01-01T00:00:00Z, the earliest time a zip entry can hold


def source_date_epoch() -> int:
    """The build's time (s since 1970, UTC): $SOURCE_DATE_EPOCH if set (reproducible-builds.org),
    else 1980-01-01. ValueError if it is set to something other than a whole number >= 0."""
    text = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if not text:
        return ZIP_EPOCH
    if not text.isdigit():
        raise ValueError(f"SOURCE_DATE_EPOCH = {text!r}: must be a whole number of seconds >= 0")
    return int(text)


def fmu_guid(model_description: bytes) -> str:
    """The GUID (FMI 3.0: instantiationToken) of a model description: uuid5 of the model version
    and the SHA-256 of the description with its GUID and date blanked. The same interface (variables,
    units, capabilities, generation tool, model version) gives the same GUID; any change, another."""
    blanked = IDENTITY.sub(rb'\1=""', model_description)
    digest = hashlib.sha256(blanked).hexdigest()
    return str(uuid.uuid5(GUID_NAMESPACE, f"flexswim {model.__version__} {digest}"))


def make_reproducible(fmu: Path) -> None:
    """Rewrite the FMU in place so that its bytes depend on its content only: the model
    description's GUID from :func:`fmu_guid` and its date from :func:`source_date_epoch`; entries
    sorted by name, each with that time (not before 1980), mode 0644 (binaries 0755), made on Unix,
    stored."""
    with zipfile.ZipFile(fmu) as src:
        entries = {info.filename: src.read(info) for info in src.infolist() if not info.is_dir()}
    epoch = source_date_epoch()
    xml = entries["modelDescription.xml"]
    if len(IDENTITY.findall(xml)) != 2:
        raise RuntimeError("the model description does not hold one GUID and one date, as pythonfmu writes")
    guid = fmu_guid(xml).encode()
    date = time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime(epoch)).encode()

    def identity(match: re.Match[bytes]) -> bytes:
        return match[1] + b'="' + (date if match[1] == b"generationDateAndTime" else guid) + b'"'

    entries["modelDescription.xml"] = IDENTITY.sub(identity, xml)
    stamp = time.gmtime(max(epoch, ZIP_EPOCH))[:6]
    rewritten = fmu.with_suffix(".reproducible")
    with zipfile.ZipFile(rewritten, "w", zipfile.ZIP_STORED) as dst:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=stamp)
            info.create_system = 3  # Unix, so that the mode below is read
            mode = 0o755 if name.startswith("binaries/") else 0o644
            info.external_attr = (stat.S_IFREG | mode) << 16
            dst.writestr(info, entries[name])
    rewritten.replace(fmu)


# The status front of each FMI version: its C source, and the folder of the FMU's Linux binary.
SHIM_SOURCES = fronts.SOURCES
LINUX_FOLDERS = {2: "binaries/linux64", 3: "binaries/x86_64-linux"}
SHIM_SOURCE = SHIM_SOURCES[2]


def _front_with_status_shim(fmu: Path, tmp: Path, model_name: str = MODEL_NAME, fmi: int = 2) -> None:
    # Rewrite the FMU: pythonfmu's Linux binary NAME.so becomes NAME.pythonfmu.so (the name
    # the front loads), the front (prebuilt or compiled) takes its place.
    linux_binary = f"{LINUX_FOLDERS[fmi]}/{model_name}.so"
    wrapper_binary = f"{LINUX_FOLDERS[fmi]}/{model_name}.pythonfmu.so"
    shim, how = fronts.front_binary(tmp, fmi)
    if shim is None:
        wrapper = "pythonfmu" if fmi == 2 else "pythonfmu3"
        warnings.warn(
            f"the FMU's status front (fmu/fmi/{SHIM_SOURCES[fmi]}): {how}; the FMU ships {wrapper}'s "
            f"binary alone: refusals are fmi{fmi}Fatal and their reasons reach the host's log only "
            "under debug logging (they still go to stderr)",
            stacklevel=3,
        )
        return
    with zipfile.ZipFile(fmu) as src:
        if linux_binary not in src.namelist():
            return  # no Linux binary to front (a platform this pythonfmu wheel does not carry)
    rewritten = fmu.with_suffix(".shimmed")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == linux_binary:
                item.filename = wrapper_binary
            dst.writestr(item, data)
        dst.write(shim, linux_binary)
    rewritten.replace(fmu)
