"""The status fronts' binaries (fmu.fmi.fronts): prebuilt for Linux x86-64, compiled where needed.

References: the sources (the manifest's recipe digest, the functions they export), the committed
binaries' bytes (a compile with the compiler the manifest names gives them exactly), the FMUs
built with and without a compiler, and the FMU a user without a compiler builds from the installed
wheel (its binary is the prebuilt front, and it refuses a bad input with fmiError as only the front
does; pythonfmu's wrapper alone answers fmiFatal).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
pytest.importorskip("pythonfmu3")

from flexswim.fmu.fmi import build, fronts  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from support.venvs import pip_install, venv_seeing_dev_packages  # noqa: E402
from test_fmu import ERROR, LINUX, Slave  # noqa: E402  (same folder, on sys.path under pytest)

ROOT = Path(__file__).resolve().parents[3]
COMPILERS = ("cc", "gcc", "clang")
VERSIONS = pytest.mark.parametrize("fmi", [2, 3], ids=["fmi2", "fmi3"])


def sources(tmp_path: Path, fmi: int) -> tuple[Path, list[str]]:
    return fronts.write_sources(tmp_path / f"sources{fmi}", fmi)


def committed(fmi: int) -> bytes:
    return (fronts.PREBUILT / fronts.BINARIES[fmi]).read_bytes()


@pytest.fixture
def no_compiler(tmp_path, monkeypatch):
    """PATH holds no C compiler and CC is unset."""
    empty = tmp_path / "bin-without-cc"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.delenv("CC", raising=False)
    assert not any(shutil.which(c) for c in COMPILERS)


@pytest.fixture
def stale_manifest(tmp_path, monkeypatch):
    """A manifest whose recipes are not these sources' (as after an edit of status_shim.c)."""
    data = fronts.manifest()
    for entry in data["fronts"].values():
        entry["recipe_sha256"] = "0" * 64
    path = tmp_path / "prebuilt" / "manifest.json"
    path.parent.mkdir()
    path.write_text(json.dumps(data))
    monkeypatch.setattr(fronts, "MANIFEST", path)


@VERSIONS
def test_the_prebuilt_front_was_compiled_from_these_sources(fmi, tmp_path):
    """The manifest's recipe digest is the sources' (so an edit of a front's source, or another
    FMI 3.0 header, makes the build compile it), and the binary is the one the manifest names."""
    entry = fronts.manifest()["fronts"][str(fmi)]
    folder, files = sources(tmp_path, fmi)
    assert entry["recipe_sha256"] == fronts.recipe_digest(folder, files)
    assert entry["sources"] == files and entry["binary"] == fronts.BINARIES[fmi]
    assert hashlib.sha256(committed(fmi)).hexdigest() == entry["sha256"]
    assert fronts.is_x86_64_linux_library(committed(fmi))
    assert fronts.prebuilt_front(fmi, entry["recipe_sha256"]) == (fronts.PREBUILT / entry["binary"], "")
    assert entry["glibc"] == fronts.glibc_needed(fronts.PREBUILT / entry["binary"]) == "2.34"


def test_a_changed_source_makes_the_recipe_another(tmp_path):
    folder, files = sources(tmp_path, 3)
    digest = fronts.recipe_digest(folder, files)
    (folder / files[0]).write_text((folder / files[0]).read_text() + "\n/* edited */\n")
    assert fronts.recipe_digest(folder, files) != digest
    path, why = fronts.prebuilt_front(3, fronts.recipe_digest(folder, files))
    assert path is None and "other sources" in why


@VERSIONS
def test_the_prebuilt_front_exports_the_functions_its_sources_export(fmi, tmp_path):
    """Every function the sources define EXPORT (FMI 3.0: with the generated forwards; FMI 2.0: and
    those its FORWARD macro defines, the wrapper's functions it lists) resolves in the committed
    binary; their static helpers do not (-fvisibility=hidden)."""
    folder, files = sources(tmp_path, fmi)
    text = "\n".join((folder / name).read_text() for name in files[:2])
    names = set(re.findall(r"EXPORT\s+[\w\s*]*?\b(fmi[23]\w+)\s*\(", text))
    names |= set(re.findall(r"\bX\((fmi2\w+)\)", text))
    assert len(names) > (20 if fmi == 2 else 60)
    lib = ctypes.CDLL(str(fronts.PREBUILT / fronts.BINARIES[fmi]))  # no constructor: loads nothing
    assert [n for n in sorted(names) if not hasattr(lib, n)] == []
    assert not hasattr(lib, "load_wrapper") and not hasattr(lib, "settle")


@VERSIONS
def test_compiling_the_sources_gives_the_committed_binary(fmi, tmp_path):
    """Never stale: with the compiler that built them (the manifest names it), the sources compile
    to the committed bytes. ``python -m flexswim.fmu.fmi.fronts`` refreshes them."""
    try:
        version = fronts.compiler_version()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("no C compiler")
    if version != fronts.manifest()["compiler"]:
        pytest.skip(
            f"the prebuilt fronts were compiled by {fronts.manifest()['compiler']!r}, here {version!r}"
        )
    assert fronts.compile_status_shim(tmp_path / "front.so", fmi).read_bytes() == committed(fmi)


def test_the_elf_check_takes_x86_64_linux_libraries_only():
    assert fronts.is_x86_64_linux_library(committed(2))
    aarch64 = bytearray(committed(2))
    aarch64[18:20] = (183).to_bytes(2, "little")  # EM_AARCH64
    assert not fronts.is_x86_64_linux_library(bytes(aarch64))
    import pythonfmu

    dll = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "win64" / "pythonfmu-export.dll"
    assert not fronts.is_x86_64_linux_library(dll.read_bytes())
    assert not fronts.is_x86_64_linux_library(b"version https://git-lfs.github.com/spec/v1\n")


@VERSIONS
def test_without_a_compiler_the_fmu_gets_the_prebuilt_front(fmi, tmp_path, no_compiler, caplog):
    """No warning, and the FMU's Linux binary is the committed front over the wrapper."""
    with warnings.catch_warnings(), caplog.at_level(logging.INFO, logger=fronts.__name__):
        warnings.simplefilter("error")
        path = build.build_fmu(tmp_path / "Swimmer.fmu", fmi=fmi)
    assert f"FMI {fmi} status front: the prebuilt" in caplog.text
    with zipfile.ZipFile(path) as z:
        assert z.read(f"{LINUX[fmi]}/Swimmer.so") == committed(fmi)
        assert f"{LINUX[fmi]}/Swimmer.pythonfmu.so" in z.namelist()


@VERSIONS
def test_the_fmu_is_the_same_bytes_with_and_without_a_compiler(fmi, tmp_path, monkeypatch):
    """The prebuilt front is used when current, so the machine's compiler does not enter the FMU;
    a forced compile (FLEXSWIM_FMU_FRONT=compile) with the manifest's compiler gives the same bytes."""
    with_cc = build.build_fmu(tmp_path / "cc" / "Swimmer.fmu", fmi=fmi).read_bytes()
    empty = tmp_path / "empty"
    empty.mkdir()
    with monkeypatch.context() as m:
        m.setenv("PATH", str(empty))
        m.delenv("CC", raising=False)
        without = build.build_fmu(tmp_path / "nocc" / "Swimmer.fmu", fmi=fmi).read_bytes()
    assert with_cc == without
    try:
        same_compiler = fronts.compiler_version() == fronts.manifest()["compiler"]
    except (OSError, subprocess.CalledProcessError):
        same_compiler = False
    if same_compiler:
        monkeypatch.setenv("FLEXSWIM_FMU_FRONT", "compile")
        assert build.build_fmu(tmp_path / "forced" / "Swimmer.fmu", fmi=fmi).read_bytes() == without


def test_a_stale_prebuilt_front_is_compiled_where_a_compiler_is(tmp_path, stale_manifest, caplog):
    try:
        fronts.compiler_version()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("no C compiler")
    with warnings.catch_warnings(), caplog.at_level(logging.INFO, logger=fronts.__name__):
        warnings.simplefilter("error")
        path = build.build_fmu(tmp_path / "Swimmer.fmu", fmi=2)
    assert "FMI 2 status front: compiled with" in caplog.text
    with zipfile.ZipFile(path) as z:
        assert f"{LINUX[2]}/Swimmer.pythonfmu.so" in z.namelist()


@VERSIONS
def test_neither_a_current_prebuilt_front_nor_a_compiler_warns_and_ships_the_wrapper_alone(
    fmi, tmp_path, no_compiler, stale_manifest
):
    with pytest.warns(UserWarning, match=f"other sources.*did not compile.*binary alone.*fmi{fmi}Fatal"):
        path = build.build_fmu(tmp_path / "Swimmer.fmu", fmi=fmi)
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
    assert f"{LINUX[fmi]}/Swimmer.so" in names and f"{LINUX[fmi]}/Swimmer.pythonfmu.so" not in names


@pytest.fixture
def old_glibc(monkeypatch):
    """This machine's glibc is older than the prebuilt fronts need (RHEL 8's 2.28)."""
    monkeypatch.setattr(fronts.platform, "libc_ver", lambda *a, **k: ("glibc", "2.28"))


def test_on_an_older_glibc_the_front_is_compiled(tmp_path, old_glibc, caplog):
    """Such a machine likely runs the FMU too, and could not load the prebuilt front (nor the FMU)."""
    try:
        fronts.compiler_version()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("no C compiler")
    with caplog.at_level(logging.INFO, logger=fronts.__name__):
        fronts.front_binary(tmp_path, 2)
    assert "FMI 2 status front: compiled with" in caplog.text


def test_on_an_older_glibc_without_a_compiler_the_wrapper_ships_alone(tmp_path, old_glibc, no_compiler):
    with pytest.warns(UserWarning, match=r"needs glibc >= 2\.34, this machine has 2\.28.*binary alone"):
        path = build.build_fmu(tmp_path / "Swimmer.fmu", fmi=3)
    with zipfile.ZipFile(path) as z:
        assert f"{LINUX[3]}/Swimmer.pythonfmu.so" not in z.namelist()


def test_a_forced_compile_that_fails_falls_back_to_the_prebuilt_front(tmp_path, no_compiler, monkeypatch):
    monkeypatch.setenv("FLEXSWIM_FMU_FRONT", "compile")
    with pytest.warns(UserWarning, match="FRONT=compile: the FMI 2 status front did not compile"):
        path = build.build_fmu(tmp_path / "Swimmer.fmu", fmi=2)
    with zipfile.ZipFile(path) as z:
        assert z.read(f"{LINUX[2]}/Swimmer.so") == committed(2)


def test_a_malformed_front_setting_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXSWIM_FMU_FRONT", "always")
    with pytest.raises(ValueError, match="FLEXSWIM_FMU_FRONT = 'always'.*auto, compile"):
        fronts.front_binary(tmp_path, 2)


def test_the_front_is_compiled_on_linux_x86_64_only(tmp_path, monkeypatch):
    """A compile elsewhere (macOS, Linux on ARM) would put another platform's binary in the FMU's
    Linux x86-64 folder: refused, so the build uses the prebuilt front or warns."""
    monkeypatch.setattr(fronts.platform, "machine", lambda: "aarch64")
    assert fronts.host_platform() is None
    with pytest.raises(OSError, match="built for x86_64-linux.*aarch64"):
        fronts.compile_status_shim(tmp_path / "front.so", 2)


# The wheel, installed where no compiler can be found (issue 26, acceptance 5).


def _venv_with_the_wheel(tmp_path: Path) -> tuple[Path, Path]:
    """Build the wheel, install it (--no-deps) into a fresh virtual environment that sees the
    development environment's packages through a .pth line (as tests/test_packaging.py does)."""
    wheels = tmp_path / "wheels"
    p = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(wheels), str(ROOT)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    (wheel,) = wheels.glob("flexswim-*.whl")
    env_dir = tmp_path / "venv"
    pip_install(venv_seeing_dev_packages(env_dir), str(wheel), cwd=tmp_path)
    return env_dir, wheel


@pytest.mark.slow
def test_the_installed_wheel_builds_fmus_with_the_front_where_no_compiler_is(tmp_path):
    env_dir, wheel = _venv_with_the_wheel(tmp_path)
    # A pure wheel: the prebuilt fronts are the FMU's content for its Linux folder, not this Python's.
    assert wheel.name.endswith("-py3-none-any.whl")
    with zipfile.ZipFile(wheel) as z:
        packed = {n: z.read(n) for n in z.namelist() if "/fmi/prebuilt/" in n}
    assert packed["flexswim/fmu/fmi/prebuilt/manifest.json"] == fronts.MANIFEST.read_bytes()
    for fmi in (2, 3):
        assert packed[f"flexswim/fmu/fmi/prebuilt/{fronts.BINARIES[fmi]}"] == committed(fmi)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "CC")}
    env["PATH"] = str(env_dir / "bin")  # the venv's python, pip and flexswim: no C compiler
    assert not any(shutil.which(c, path=env["PATH"]) for c in COMPILERS)
    for fmi in (2, 3):
        out = work / f"fmi{fmi}" / "Swimmer.fmu"
        cmd = [str(env_dir / "bin" / "flexswim"), "fmu", "build", "--fmi", str(fmi), "-o", str(out)]
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=work, env=env, timeout=300)
        assert p.returncode == 0, p.stderr[-3000:]
        assert "warning" not in p.stderr, p.stderr  # the CLI prints each build warning as a line
        with zipfile.ZipFile(out) as z:
            assert z.read(f"{LINUX[fmi]}/Swimmer.so") == committed(fmi)
            assert f"{LINUX[fmi]}/Swimmer.pythonfmu.so" in z.namelist()
        _check_the_front_answers(out)


def _check_the_front_answers(fmu: Path) -> None:
    """A few steps in fmpy, then refusals as fmiError: an input out of range at DoStep (pythonfmu's
    wrapper alone answers fmi2Fatal; pythonfmu3's fmi3Error), an invalid mode at initialisation
    (either wrapper alone: fmiFatal, measured on FMUs built with a stale manifest and no compiler)."""
    slave = Slave(fmu).init()
    try:
        for _ in range(3):
            assert slave.step(0.1) == 0
        assert slave.outputs()["x"] != 0.0
        slave.set("amplitude", 0.9)  # A* = 0.9 > 0.5
        assert slave.step(0.1) == ERROR
        assert any("input rejected" in m and "amplitude" in m for _, m in slave.messages)
    finally:
        slave.close()
    slave = Slave(fmu, {"motion": "dragged"})
    try:
        with pytest.raises(FMICallException) as refused:
            slave.init()
        assert refused.value.status == ERROR
    finally:
        slave.close()
