"""The Python API at the import root (flexswim/__init__.py, flexswim/api.py): the same options as the
CLI, the same results, clear errors, the time series and the figure, sweeps and fits, the FMU; and the
example docs/from_python.py runs as written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from flexswim.fmu.model.schema import Spec
from pydantic import ValidationError
from support.server import PNG

import flexswim

ROOT = Path(__file__).resolve().parents[1]
COARSE = {"panels": 10, "steps_per_period": 20, "wake_cutoff": 3.0, "tolerance": 1e-2}


def test_import_is_quick_and_names_the_api():
    # import flexswim loads no numerics (numba compiles on first use only) and names the whole API.
    code = (
        "import sys, flexswim; print(flexswim.__version__, 'numba' in sys.modules, 'pandas' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == [flexswim.fmu.__version__, "False", "False"]
    for name in ("simulate", "sweep", "fit", "build_fmu", "Spec", "Client", "Result", "SweepResult"):
        assert name in dir(flexswim) and getattr(flexswim, name) is not None
    assert flexswim.Spec is Spec
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        flexswim.simulat  # noqa: B018


def test_a_spec_as_options_dict_spec_or_file_gives_the_same_result(tmp_path):
    # Linear theory (milliseconds): the four ways of giving one spec answer the same numbers.
    by_options = flexswim.simulate(amplitude=0.02, cp=0.01, method="linear")
    spec = {"gait": {"amplitude": 0.02}, "drag": {"cp": 0.01}, "numerics": {"method": "linear"}}
    by_dict = flexswim.simulate(spec)
    by_spec = flexswim.simulate(Spec.model_validate(spec))
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    by_file = flexswim.simulate(path)
    results = [by_options, by_dict, by_spec, by_file]
    assert len({r.St for r in results}) == 1 and by_options.St > 0
    assert all(isinstance(r, flexswim.Result) and r.spec == by_options.spec for r in results)
    # Options override the spec; the spec dict given is not changed.
    towed = flexswim.simulate(spec, towed_speed=0.5)
    assert towed.spec["motion"] == {"type": "towed", "speed": 0.5} and "motion" not in spec
    assert towed.thrust_coefficient is not None
    # The same as the CLI's --json document.
    cli = subprocess.run(
        [sys.executable, "-m", "flexswim.clients.cli", "simulate", "--amplitude", "0.02", "--cp", "0.01"]
        + ["--method", "linear", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(cli.stdout)["St"] == by_options.St
    assert by_options.to_dict()["St"] == by_options.St and by_options.units["U"] == "m/s"


def test_bad_input_is_refused_with_the_reason():
    with pytest.raises(
        TypeError, match=r"unexpected keyword argument 'amplitdue'; the spec options are: .*amplitude"
    ):
        flexswim.simulate(amplitdue=0.2)
    with pytest.raises(ValidationError, match=r"allowed range is 0 <= A\* <= 0.5"):
        flexswim.simulate(amplitude=0.9)
    with pytest.raises(ValueError, match="heave does not apply to gait type 'wave'"):
        flexswim.simulate(heave=0.01)
    with pytest.raises(ValueError, match="unknown top-level key 'gate'"):
        flexswim.simulate({"gate": {}})
    with pytest.raises(TypeError, match="a Spec, a dict or a file's path, not int"):
        flexswim.simulate(3)
    with pytest.raises(ValueError, match="workers: a number of processes >= 1, not 0"):
        flexswim.sweep("vortex-drag", workers=0)
    with pytest.raises(ValueError, match="neither a preset"):
        flexswim.sweep("no-such-preset")
    with pytest.raises(ValueError, match="fmi: 2 or 3, not 4"):
        flexswim.build_fmu("x.fmu", fmi=4)
    with pytest.raises(ValueError, match="linear theory computes no time series"):
        flexswim.simulate(method="linear").timeseries  # noqa: B018


def test_a_run_gives_its_time_series_and_figure(tmp_path):
    seen = []
    r = flexswim.simulate(amplitude=0.2, progress=lambda f, m: seen.append(f), **COARSE)
    assert r.converged and 0.15 < r.St < 0.3
    assert seen and all(0 <= f <= 1 for f in seen) and seen == sorted(seen)
    ts = r.timeseries
    assert list(ts.columns) == ["t", "U", "V", "x", "y", "thrust", "lateral_force", "drag", "power", "moment"]
    # One row per solver step and the initial state; the time step is T / steps_per_period.
    assert len(ts) == r.periods * COARSE["steps_per_period"] + 1
    assert ts.t.iloc[-1] == pytest.approx(r.periods / r.spec["gait"]["frequency"])
    assert ts.attrs["units"]["thrust"] == "N/m"
    assert r.plot().startswith(PNG)
    with pytest.raises(ValueError, match="frames_per_period=4"):
        r.animate(tmp_path / "wake.gif")
    assert r.plot(tmp_path / "run.svg") == tmp_path / "run.svg"
    assert (tmp_path / "run.svg").read_text().lstrip().startswith("<?xml")


def test_a_sweep_its_table_its_fit_and_its_files(tmp_path):
    cases = [{"gait": {"amplitude": a}, "numerics": COARSE} for a in (0.04, 0.06, 0.08)]
    s = flexswim.sweep(cases, workers=1, cache=tmp_path / "cache")
    table = s.cases
    assert list(table.A_star) == [0.04, 0.06, 0.08] and table.converged.all()
    assert s.fit["p"]["n"] == 3 and 0.9 < s.fit["p"]["value"] < 1.1
    assert flexswim.fit(s) == s.fit == flexswim.fit(s.documents)
    written = {p.name for p in s.write(tmp_path / "out")}
    assert {"results.json", "cases.csv"} <= written
    assert flexswim.fit(tmp_path / "out" / "results.json") == s.fit
    # The cache: the same sweep again computes nothing.
    again = flexswim.sweep(cases, workers=1, cache=tmp_path / "cache")
    assert again.provenance["computed"] == 0 and again.fit == s.fit
    with pytest.raises(ValueError, match="the sweep has no cases"):
        flexswim.sweep([])


@pytest.mark.slow
def test_the_docs_example_runs(tmp_path):
    p = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "from_python.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    assert "St = " in p.stdout and "p = " in p.stdout
    assert (tmp_path / "run.png").read_bytes().startswith(PNG)
    assert json.loads((tmp_path / "sweep" / "results.json").read_text())["fit"]["p"]["n"] == 3
    assert (tmp_path / "Swimmer.fmu").stat().st_size > 10_000


@pytest.mark.slow
def test_a_run_with_frames_kept_is_animated(tmp_path):
    from PIL import Image

    r = flexswim.simulate(amplitude=0.2, frames_per_period=2, **COARSE)
    assert r.animate(tmp_path / "wake.gif") == tmp_path / "wake.gif"
    with Image.open(tmp_path / "wake.gif") as gif:
        assert gif.n_frames == 2 * r.periods
