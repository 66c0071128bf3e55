"""The FMUs' status fronts as binaries: compiled here, or prebuilt and shipped in the package.

A front (``status_shim.c`` for FMI 2.0, ``status_shim3.c`` with its generated forwards for FMI 3.0;
build.py says what they do) becomes the FMU's Linux x86-64 binary. The package carries each one
prebuilt for that platform (``prebuilt/x86_64-linux/``), with a manifest (``prebuilt/manifest.json``)
that names the SHA-256 of the recipe it was compiled from: the source files, the compiler's flags
and libraries (:func:`recipe_digest`). :func:`front_binary` picks, for one build:

1. the prebuilt binary, when its recipe is the one these sources give (the usual case, no compiler
   needed, and the FMU's bytes do not depend on the machine's compiler), unless this machine is a
   Linux one whose glibc is older than the binary needs (the manifest's ``glibc``: 2.34);
2. else (the sources were edited, FMI 3.0's forwards came out otherwise from another
   pythonfmu3's header, or an older glibc) the front compiled with ``$CC`` (else ``cc``), only on
   a Linux x86-64 glibc machine, since the binary goes into the FMU's folder for that platform;
3. else nothing: the build warns and ships the wrapper's binary alone.

FLEXSWIM_FMU_FRONT=compile compiles even when the prebuilt binary is current (development; the
prebuilt one is still used, with a warning, if that compile fails). ``python -m
flexswim.fmu.fmi.fronts`` recompiles the prebuilt binaries and rewrites the manifest; the tests check
that the manifest matches the sources and, with the compiler named there, that a compile gives the
committed bytes.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import re
import shlex
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

from . import status_shim3

HERE = Path(__file__).resolve().parent
PREBUILT = HERE / "prebuilt"
MANIFEST = PREBUILT / "manifest.json"
PLATFORM = "x86_64-linux"  # the FMI 3.0 name of the one platform the fronts are built for
SOURCES = {2: "status_shim.c", 3: status_shim3.SOURCE}
BINARIES = {2: f"{PLATFORM}/status_shim.so", 3: f"{PLATFORM}/status_shim3.so"}
FLAGS = ("-shared", "-fPIC", "-O2", "-fvisibility=hidden")
LIBRARIES = ("-ldl", "-lpthread")
MODES = ("auto", "compile")
ELF_X86_64 = 62  # e_machine of an x86-64 ELF file

log = logging.getLogger(__name__)


def write_sources(folder: Path, fmi: int) -> tuple[Path, list[str]]:
    """The front's sources: the folder to compile in and the files of the recipe (the main source
    first). FMI 2.0: this package's folder; FMI 3.0: written into ``folder`` (status_shim3.py)."""
    if fmi == 2:
        return HERE, [SOURCES[2]]
    main = status_shim3.write_sources(Path(folder))
    return main.parent, [SOURCES[3], status_shim3.FORWARDS, *status_shim3.HEADERS]


def recipe_digest(folder: Path, files: list[str]) -> str:
    """SHA-256 of what determines the binary, bar the compiler: each file's name and bytes, the
    flags and the libraries."""
    digest = hashlib.sha256()
    for name in files:
        data = (folder / name).read_bytes()
        digest.update(f"{name}\0{len(data)}\0".encode() + data)
    digest.update("\0".join((*FLAGS, *LIBRARIES)).encode())
    return digest.hexdigest()


def compiler() -> list[str]:
    return shlex.split(os.environ.get("CC") or "cc")


def host_platform() -> str | None:
    """PLATFORM if this machine is Linux x86-64 with glibc (a compile here gives that platform's
    binary), else None."""
    on_linux = sys.platform.startswith("linux") and platform.machine().lower() in ("x86_64", "amd64")
    return PLATFORM if on_linux and platform.libc_ver()[0] == "glibc" else None


def compile_status_shim(dest: Path, fmi: int = 2) -> Path:
    """Compile the status front of FMI version ``fmi`` into ``dest`` (a shared library) with
    ``$CC`` (else ``cc``). OSError on a machine other than Linux x86-64 with glibc (the binary
    would be for another platform than the FMU's folder it goes into); CalledProcessError/OSError
    when the compiler fails or is missing."""
    if host_platform() is None:
        raise OSError(
            f"the front is built for {PLATFORM} (glibc); this machine is {sys.platform} "
            f"{platform.machine()} {platform.libc_ver()[0] or 'without glibc'}"
        )
    dest = Path(dest).resolve()
    folder, files = write_sources(dest.parent / f"front{fmi}", fmi)
    # Run in the source's folder with its bare name: no path of this machine enters the binary.
    cmd = [*compiler(), *FLAGS, "-o", str(dest), files[0], *LIBRARIES]
    subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=folder)
    return dest


def manifest() -> dict:
    """The prebuilt binaries' manifest ({} if there is none)."""
    return json.loads(MANIFEST.read_text()) if MANIFEST.is_file() else {}


def is_x86_64_linux_library(data: bytes) -> bool:
    """Whether ``data`` is a 64-bit little-endian ELF shared object for x86-64."""
    return (
        data[:4] == b"\x7fELF"
        and data[4:6] == b"\x02\x01"
        and int.from_bytes(data[16:18], "little") == 3  # ET_DYN
        and int.from_bytes(data[18:20], "little") == ELF_X86_64
    )


def prebuilt_front(fmi: int, digest: str) -> tuple[Path | None, str]:
    """The prebuilt binary of FMI version ``fmi`` if it was compiled from the recipe ``digest``, is
    an x86-64 Linux library whose SHA-256 is the manifest's and, on a Linux machine, this machine's
    glibc can load it; else None and why not."""
    entry = manifest().get("fronts", {}).get(str(fmi))
    if entry is None:
        return None, f"no prebuilt front in {MANIFEST}"
    path = PREBUILT / entry["binary"]
    if entry["recipe_sha256"] != digest:
        return None, f"the prebuilt {entry['binary']} was compiled from other sources than these"
    data = path.read_bytes() if path.is_file() else b""
    if hashlib.sha256(data).hexdigest() != entry["sha256"] or not is_x86_64_linux_library(data):
        return None, f"{path} is missing or not the x86-64 Linux library the manifest names"
    libc, version = platform.libc_ver()
    if libc == "glibc" and _version(version) < _version(entry["glibc"]):
        # Likely the host that will run the FMU: a front it cannot load would fail the whole FMU.
        return (
            None,
            f"the prebuilt {entry['binary']} needs glibc >= {entry['glibc']}, this machine has {version}",
        )
    return path, ""


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", text))


def front_binary(tmp: Path, fmi: int) -> tuple[Path | None, str]:
    """The front to make the FMU's Linux x86-64 binary (module docstring: prebuilt, else
    compiled, else None) and how it was found, or why there is none."""
    mode = os.environ.get("FLEXSWIM_FMU_FRONT", "auto").strip() or "auto"
    if mode not in MODES:
        raise ValueError(f"FLEXSWIM_FMU_FRONT = {mode!r}: allowed values are {', '.join(MODES)}")
    folder, files = write_sources(Path(tmp) / f"sources{fmi}", fmi)
    prebuilt, stale = prebuilt_front(fmi, recipe_digest(folder, files))
    if prebuilt is not None and mode == "auto":
        log.info("FMI %d status front: the prebuilt %s", fmi, prebuilt)
        return prebuilt, f"prebuilt (fmu/fmi/{prebuilt.relative_to(HERE)})"
    try:
        compiled = compile_status_shim(Path(tmp) / f"front{fmi}.so", fmi)
    except (OSError, subprocess.CalledProcessError) as exc:
        failed = str(getattr(exc, "stderr", None) or exc).strip()[:300]
        if prebuilt is None:
            return None, f"{stale}, and the front did not compile ({failed})"
        warnings.warn(
            f"FLEXSWIM_FMU_FRONT=compile: the FMI {fmi} status front did not compile ({failed}); "
            f"the FMU ships the prebuilt fmu/fmi/{prebuilt.relative_to(HERE)}",
            stacklevel=4,
        )
        return prebuilt, f"prebuilt (fmu/fmi/{prebuilt.relative_to(HERE)})"
    log.info("FMI %d status front: compiled with %s", fmi, shlex.join(compiler()))
    return compiled, f"compiled with {shlex.join(compiler())}"


def compiler_version() -> str:
    """The first line of the compiler's --version (the manifest's record of what built the binaries)."""
    out = subprocess.run([*compiler(), "--version"], check=True, capture_output=True, text=True).stdout
    return out.splitlines()[0].strip()


def glibc_needed(path: Path) -> str:
    """The newest GLIBC_x.y symbol version named in a binary (the oldest glibc that can load it)."""
    versions = {_version(v.decode()) for v in re.findall(rb"GLIBC_(\d+(?:\.\d+)+)", path.read_bytes())}
    return ".".join(map(str, max(versions))) if versions else ""


def refresh() -> dict:
    """Recompile both prebuilt fronts into prebuilt/ and rewrite the manifest; returns it."""
    entries = {}
    with tempfile.TemporaryDirectory(prefix="flexswim-fronts-") as tmp:
        for fmi in SOURCES:
            folder, files = write_sources(Path(tmp) / f"sources{fmi}", fmi)
            dest = PREBUILT / BINARIES[fmi]
            dest.parent.mkdir(parents=True, exist_ok=True)
            # Compiled in the temporary folder (FMI 3.0's sources are written beside the output).
            dest.write_bytes(compile_status_shim(Path(tmp) / f"front{fmi}.so", fmi).read_bytes())
            entries[str(fmi)] = {
                "binary": BINARIES[fmi],
                "sha256": hashlib.sha256(dest.read_bytes()).hexdigest(),
                "recipe_sha256": recipe_digest(folder, files),
                "sources": files,
                "glibc": glibc_needed(dest),
            }
    data = {
        "platform": PLATFORM,
        "compiler": compiler_version(),
        "flags": [*FLAGS, *LIBRARIES],
        "fronts": entries,
    }
    MANIFEST.write_text(json.dumps(data, indent=2) + "\n")
    return data


if __name__ == "__main__":
    print(json.dumps(refresh(), indent=2))
