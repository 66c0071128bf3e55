"""Reproducible FMU builds (fmu.fmi.build): two builds of one version are the same bytes.

Reference: the builds themselves (SHA-256 of the files), fmpy's validation, and the rules the build
states: the GUID / instantiationToken from the model version and the interface, the date from
SOURCE_DATE_EPOCH (else 1980-01-01), sorted entries with one time and fixed modes.
"""

from __future__ import annotations

import hashlib
import stat
import subprocess
import uuid
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from flexswim.fmu import __version__  # noqa: E402
from flexswim.fmu.fmi import build  # noqa: E402
from fmpy import read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def model_description(path) -> bytes:
    with zipfile.ZipFile(path) as z:
        return z.read("modelDescription.xml")


@pytest.mark.parametrize("fmi", [2, 3], ids=["fmi2", "fmi3"])
def test_two_cli_builds_are_byte_identical_and_validate(fmi, tmp_path, monkeypatch):
    if fmi == 3:
        pytest.importorskip("pythonfmu3")
    from flexswim.clients.cli import main

    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    paths = [tmp_path / name / "Swimmer.fmu" for name in ("first", "second")]
    for path in paths:
        assert main(["fmu", "build", "--fmi", str(fmi), "-o", str(path)]) == 0
    assert sha256(paths[0]) == sha256(paths[1])
    assert validate_fmu(str(paths[0])) == []
    md = read_model_description(str(paths[0]))
    assert md.fmiVersion == f"{fmi}.0" and md.version == __version__
    assert md.guid == build.fmu_guid(model_description(paths[0]))
    assert uuid.UUID(md.guid).version == 5
    assert md.generationDateAndTime == "1980-01-01T00:00:00+00:00"
    with zipfile.ZipFile(paths[0]) as z:
        infos = z.infolist()
    names = [i.filename for i in infos]
    assert names == sorted(names) and len(set(names)) == len(names)
    linux = "binaries/linux64/Swimmer.so" if fmi == 2 else "binaries/x86_64-linux/Swimmer.so"
    assert "modelDescription.xml" in names and linux in names
    for info in infos:
        mode = stat.S_IMODE(info.external_attr >> 16)
        assert mode == (0o755 if info.filename.startswith("binaries/") else 0o644), info.filename
        assert stat.S_ISREG(info.external_attr >> 16) and info.create_system == 3
        assert info.date_time == (1980, 1, 1, 0, 0, 0) and info.compress_type == zipfile.ZIP_STORED


def test_source_date_epoch_sets_the_date_but_not_the_guid(tmp_path, monkeypatch):
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    plain = build.build_fmu(tmp_path / "plain" / "Swimmer.fmu")
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1766534400")  # 2025-12-24T00:00:00Z
    dated = build.build_fmu(tmp_path / "dated" / "Swimmer.fmu")
    md_plain, md_dated = (read_model_description(str(p)) for p in (plain, dated))
    assert md_dated.generationDateAndTime == "2025-12-24T00:00:00+00:00"
    assert md_dated.guid == md_plain.guid  # the date is not part of the interface
    with zipfile.ZipFile(dated) as z:
        assert {i.date_time for i in z.infolist()} == {(2025, 12, 24, 0, 0, 0)}
    assert sha256(dated) != sha256(plain)
    assert validate_fmu(str(dated)) == []


@pytest.mark.parametrize("value", ["yesterday", "-5", "1.5"])
def test_a_malformed_source_date_epoch_is_refused(value, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    with pytest.raises(ValueError, match="SOURCE_DATE_EPOCH"):
        build.source_date_epoch()


def test_the_guid_follows_the_interface_and_the_model_version(monkeypatch):
    xml = (
        b'<fmiModelDescription fmiVersion="2.0" modelName="Swimmer" guid="%s" '
        b'generationDateAndTime="%s"><ModelVariables><ScalarVariable name="x" '
        b'description="%s"/></ModelVariables></fmiModelDescription>'
    )
    guid = build.fmu_guid(xml % (b"a", b"2026-01-01T00:00:00+00:00", b"position"))
    assert build.fmu_guid(xml % (b"b", b"1999-01-01T00:00:00+00:00", b"position")) == guid
    assert build.fmu_guid(xml % (b"a", b"2026-01-01T00:00:00+00:00", b"speed")) != guid
    monkeypatch.setattr(build.model, "__version__", "9.9.9")
    assert build.fmu_guid(xml % (b"a", b"2026-01-01T00:00:00+00:00", b"position")) != guid


def test_the_status_front_compiles_to_the_same_bytes_without_a_path(tmp_path):
    """Two compiles into different folders: the same bytes, and neither the source's folder nor the
    output's in them (the build compiles in the source's folder, by its bare name)."""
    for name in ("a", "b-other"):
        (tmp_path / name).mkdir()
    try:
        first = build.compile_status_shim(tmp_path / "a" / "shim.so")
        second = build.compile_status_shim(tmp_path / "b-other" / "front.so")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("no working C compiler")
    data = first.read_bytes()
    assert data == second.read_bytes()
    source_dir = str(Path(build.__file__).resolve().parent).encode()
    assert source_dir not in data and str(tmp_path).encode() not in data
