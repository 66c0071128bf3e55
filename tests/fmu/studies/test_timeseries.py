"""Time series of a run (flexswim.fmu.studies.timeseries) and `simulate --timeseries`: the CSV and the
HDF5 file hold the same numbers with their units, they cover the run the result summarises, and
the power column agrees with small-amplitude linear theory's P (coarse numerics: a few seconds)."""

from __future__ import annotations

import contextlib
import io
import json
import math

import h5py
import numpy as np
import pytest
from flexswim.clients.cli import main
from flexswim.fmu.model.linear import linear_result
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.steady import run
from flexswim.fmu.studies import timeseries as ts

# A free swimmer, coarse: converges in about 20 periods.
FAST = ["--panels", "10", "--steps-per-period", "16", "--max-periods", "40", "--tolerance", "0.01"]


def _simulate(*argv: str) -> tuple[int, dict, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["simulate", "--json", *argv])
    return rc, json.loads(out.getvalue()), err.getvalue()


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The same run written once as CSV and once as HDF5 (the solver is deterministic)."""
    d = tmp_path_factory.mktemp("series")
    runs = {}
    for name in ("run.csv", "run.h5"):
        rc, doc, err = _simulate(*FAST, "--timeseries", str(d / name))
        assert rc == 0, err
        runs[name] = (doc, d / name)
    return runs


def test_csv_and_hdf5_hold_the_same_numbers_and_the_same_spec(both):
    (doc_csv, csv_path), (doc_h5, h5_path) = both["run.csv"], both["run.h5"]
    assert {k: v for k, v in doc_csv.items() if k != "wall_time"} == {
        k: v for k, v in doc_h5.items() if k != "wall_time"
    }
    a, spec_a = ts.read_timeseries(csv_path)
    b, spec_b = ts.read_timeseries(h5_path)
    assert list(a) == list(ts.COLUMNS) and list(b) == list(ts.COLUMNS)
    for name in ts.COLUMNS:  # %.17g in the CSV reads back to the HDF5's float64 exactly
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert spec_a == spec_b == doc_csv["spec"]
    assert np.isfinite(a["power"]).all() and a["power"][1:].any()


def test_the_series_covers_the_run_and_its_last_period_mean_is_the_result_speed(both):
    doc, path = both["run.csv"]
    s, _ = ts.read_timeseries(path)
    n, T = doc["spec"]["numerics"]["steps_per_period"], 1.0 / doc["spec"]["gait"]["frequency"]
    assert len(s["t"]) == doc["periods"] * n + 1  # the state at t = 0, then one row per solver step
    assert s["t"][0] == 0.0 and s["t"][-1] == pytest.approx(doc["periods"] * T, rel=1e-12)
    # The result's U is the mean over the last period (averaged_periods 1): the same samples.
    assert doc["averaged_periods"] == 1
    assert s["U"][-n:].mean() == pytest.approx(doc["U"], rel=1e-12, abs=1e-15)
    assert s["thrust"][-n:].mean() == pytest.approx(doc["thrust"], rel=1e-12, abs=1e-15)


def test_every_column_has_its_unit_in_both_files(both):
    expected = {"t": "s", "U": "m/s", "V": "m/s", "x": "m", "y": "m", "thrust": "N/m"}
    expected |= {"lateral_force": "N/m", "drag": "N/m", "power": "W/m", "moment": "N.m/m"}
    header, names = both["run.csv"][1].read_text().splitlines()[:2]
    assert header.startswith("#") and names.split(",") == list(expected)
    for name, unit in expected.items():
        assert f"{name} [{unit}]" in header, name
    assert json.loads(header.split(" | spec: ", 1)[1]) == both["run.csv"][0]["spec"]
    with h5py.File(both["run.h5"][1]) as f:
        assert {name: f[name].attrs["unit"] for name in expected} == expected
        assert json.loads(f.attrs["spec"]) == both["run.h5"][0]["spec"]
        wake = f["wake"]
        assert wake["x"].shape == wake["y"].shape == wake["gamma"].shape and wake["x"].shape[0] > 0
        assert (
            wake.attrs["t"] == pytest.approx(f["t"][-1]) and 0 <= wake.attrs["frozen"] <= wake["x"].shape[0]
        )
        # 10 elements: the head, the 1/4 and 3/4 points of each element, the tail
        assert wake["gamma"].attrs["unit"] == "m2/s" and f["body"]["x"].shape == (22,)


def test_the_deformation_power_agrees_with_linear_theory_and_exceeds_the_thrust_power():
    # Towed slower than it would swim (0.4 m/s, A* = 0.04): thrust is positive, and the energy
    # balance P = U T + E (E > 0, the wake's energy) puts P above U T. The coarse panel run is
    # 2.9 % above linear theory's P here (1.3 % at 30 panels, T/40; 1.1 % at 60, T/80: the finite
    # amplitude's share); the total power including the reference point's motion, P - U T, would
    # be 47 % below it: the bound tells the two apart.
    data = {"gait": {"amplitude": 0.04}, "motion": {"type": "towed", "speed": 0.4}}
    data["numerics"] = {"panels": 12, "steps_per_period": 20, "max_periods": 40, "tolerance": 0.01}
    spec = Spec.model_validate(data)
    result = run(spec, keep_simulation=True)
    assert result.converged
    s = ts.series_from_simulation(result.simulation)
    P, T, U = (s[k][-20:].mean() for k in ("power", "thrust", "U"))
    linear = linear_result(
        spec.model_copy(update={"numerics": spec.numerics.model_copy(update={"method": "linear"})})
    )
    assert P > U * T > 0
    assert P == pytest.approx(linear.power, rel=0.06)


def test_every_sample_is_in_the_series_with_a_finite_power():
    spec = Spec.model_validate({"numerics": {"panels": 10, "steps_per_period": 16, "max_periods": 2}})
    s = ts.series_from_simulation(run(spec, keep_simulation=True).simulation)
    assert len(s["t"]) == 2 * 16 + 1 and all(np.isfinite(s[k]).all() for k in ts.COLUMNS)
    assert s["power"][0] == 0.0 and (s["power"][1:] != 0.0).all()  # nothing solved at t = 0


def test_bytes_are_the_file_and_an_unknown_format_is_refused(tmp_path):
    series = {name: np.linspace(0.0, 1.0, 5) * (i + 1) for i, name in enumerate(ts.COLUMNS)}
    series["power"][2] = math.pi
    spec = Spec()
    path = ts.write_timeseries(tmp_path / "a.CSV", series, spec)  # the extension in any case
    assert ts.timeseries_bytes(series, spec, "csv") == path.read_bytes()
    with h5py.File(io.BytesIO(ts.timeseries_bytes(series, spec, "hdf5"))) as f:
        np.testing.assert_array_equal(f["power"][()], series["power"])
        assert "wake" not in f  # none given
    for bad in ("a.txt", "a", "a.h5.gz"):
        with pytest.raises(ts.TimeseriesFormatError, match=r"allowed: \.csv, \.h5, \.hdf5"):
            ts.write_timeseries(tmp_path / bad, series, spec)
    with pytest.raises(ValueError, match="lacks the columns"):
        ts.timeseries_bytes({"t": series["t"]}, spec, "csv")
