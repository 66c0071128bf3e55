"""Fresh virtual environments for the install tests (tests/test_packaging.py, the wheel test of
tests/fmu/fmi/test_fronts.py): the dependencies are not downloaded again, the new environment sees
those of the development environment through a .pth line (which adds that folder to sys.path without
running its own .pth files, so the development install of flexswim stays invisible)."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
from pathlib import Path


def venv_seeing_dev_packages(env_dir: Path) -> Path:
    """A virtual environment at ``env_dir`` (no pip of its own) whose Python sees the development
    environment's packages (pip included); its python's path."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    py = env_dir / "bin" / "python"
    purelib = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(purelib, "flexswim_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return py


def pip_install(py: Path, *target: str, cwd: Path) -> None:
    """pip install --no-deps ``target`` (a wheel, a folder, -e folder) with the environment's python."""
    p = subprocess.run(
        [str(py), "-m", "pip", "install", "--quiet", "--no-deps", *target],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-3000:]
