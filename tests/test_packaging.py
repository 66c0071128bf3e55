"""Installed as a user installs it: one import root, `flexswim`; no bare `fmu`, `service` or `clients`.

Each test makes a fresh virtual environment, installs the repository into it with pip (a wheel, or
editable), and runs everything from a folder outside the repository, so that neither the working
tree nor the development install can leak in. The dependencies are not downloaded again: the new
environment sees those of the development environment through a .pth line (which adds that folder
to sys.path without running its own .pth files, so the development install of flexswim stays
invisible).
"""

from __future__ import annotations

import json
import os
import subprocess
import time
import zipfile
from pathlib import Path

import httpx
import pytest
from support.devcluster import free_port
from support.venvs import pip_install, venv_seeing_dev_packages

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


def _venv(tmp_path: Path, editable: bool) -> Path:
    env_dir = tmp_path / "venv"
    py = venv_seeing_dev_packages(env_dir)
    pip_install(py, *(["-e", str(ROOT)] if editable else [str(ROOT)]), cwd=tmp_path)
    return env_dir


def _run(env_dir: Path, *args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(list(args), capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout)


def _check_install(env_dir: Path, work: Path, full: bool) -> None:
    py, exe = str(env_dir / "bin" / "python"), str(env_dir / "bin" / "flexswim")
    for bare in ("fmu", "service", "clients"):
        p = _run(env_dir, py, "-c", f"import {bare}", cwd=work)
        assert p.returncode != 0 and "ModuleNotFoundError" in p.stderr, (bare, p.stdout, p.stderr)
    p = _run(env_dir, py, "-c", "import flexswim.fmu.model, flexswim.service, flexswim.clients", cwd=work)
    assert p.returncode == 0, p.stderr
    p = _run(env_dir, exe, "--help", cwd=work)
    assert p.returncode == 0 and "simulate" in p.stdout, p.stderr
    p = _run(env_dir, exe, "simulate", "--method", "linear", "--amplitude", "0.01", "--json", cwd=work)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["St"] > 0
    p = _run(env_dir, exe, "fmu", "build", "-o", str(work / "Swimmer.fmu"), cwd=work)
    assert p.returncode == 0, p.stderr
    with zipfile.ZipFile(work / "Swimmer.fmu") as z:
        assert any(n.startswith("resources/flexswim_model/") for n in z.namelist())
    # The Python API, outside the repository (issue 25's line, at the default numerics).
    api = "import flexswim; r = flexswim.simulate(amplitude=0.2, cp=0.01); print(r.St, r.power)"
    p = _run(env_dir, py, "-c", api, cwd=work)
    assert p.returncode == 0, p.stderr[-2000:]
    st, power = (float(x) for x in p.stdout.split())
    assert 0.2 < st < 0.3 and power > 0, p.stdout
    p = _run(env_dir, py, "-c", "import flexswim; print(flexswim.__file__)", cwd=work)
    # The wheel's copy (full: the wheel install), or the repository's folder (the editable install).
    assert Path(p.stdout.strip()).is_relative_to(ROOT) is (not full), p.stdout
    if not full:
        return
    quick = ["--panels", "8", "--steps-per-period", "16", "--wake-cutoff", "2", "--tolerance", "0.01"]
    p = _run(env_dir, exe, "simulate", *quick, "--json", cwd=work)
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(p.stdout)["converged"] is True
    p = _run(env_dir, exe, "sweep", "vortex-drag", "--quick", "--workers", "1", "--out", "sw", cwd=work)
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads((work / "sw" / "results.json").read_text())["fit"]["p"]["n"] >= 3
    port = free_port()
    log = (work / "serve.log").open("w")
    server = subprocess.Popen(
        [exe, "serve", "--port", str(port), "--db", str(work / "jobs.sqlite3"), "--workers", "1"],
        cwd=work,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            assert server.poll() is None, (work / "serve.log").read_text()[-2000:]
            try:
                if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, "the service did not become healthy"
            time.sleep(0.3)
        # The serve command says where it serves (it used to print only the Dask dashboard's URL), and
        # a browser opening that address gets the web page, whose assets the installed package holds.
        log.flush()
        assert f"flexswim: serving on http://127.0.0.1:{port}" in (work / "serve.log").read_text()
        root = httpx.get(f"http://127.0.0.1:{port}/", timeout=5)
        assert root.status_code == 200 and 'src="/web/app.js"' in root.text
        for asset in ("app.js", "app.css", "icon.svg"):
            assert httpx.get(f"http://127.0.0.1:{port}/web/{asset}", timeout=5).status_code == 200, asset
    finally:
        server.terminate()
        server.wait(timeout=30)
        log.close()


def test_a_wheel_install_provides_flexswim_only_and_works(tmp_path):
    env_dir = _venv(tmp_path, editable=False)
    work = tmp_path / "elsewhere"
    work.mkdir()
    _check_install(env_dir, work, full=True)


def test_an_editable_install_provides_flexswim_only_and_works(tmp_path):
    env_dir = _venv(tmp_path, editable=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    _check_install(env_dir, work, full=False)
