"""The FMUs the tests of this folder load, built once per test process (pytest-xdist worker)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    """The FMU of an FMI version (2 or 3), built on first use; FMI 3.0 is skipped without pythonfmu3."""
    from flexswim.fmu.fmi.build import build_fmu

    paths = {}

    def get(version):
        if version == 3:
            pytest.importorskip("pythonfmu3")
        if version not in paths:
            paths[version] = build_fmu(tmp_path_factory.mktemp(f"fmu{version}") / "Swimmer.fmu", fmi=version)
        return paths[version]

    return get
