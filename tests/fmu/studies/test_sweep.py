"""Sweeps: presets end to end, the result cache, an external Dask cluster, failed cases."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.studies import fits, presets, sweep
from pydantic import ValidationError

BIN = Path(sys.executable).parent


def small_cases(n=4, max_periods=30):
    """Fast free-swimming cases (coarse numerics) with different C_P."""
    return [
        (
            None,
            Spec.model_validate(
                {
                    "drag": {"cp": 0.01 * (i + 1)},
                    "numerics": {
                        "panels": 10,
                        "steps_per_period": 20,
                        "max_periods": max_periods,
                        "tolerance": 1e-2,
                    },
                }
            ),
        )
        for i in range(n)
    ]


@pytest.mark.slow
def test_paper_quick_end_to_end(tmp_path):
    out = tmp_path / "paper"
    p = subprocess.run(
        [str(BIN / "flexswim"), "sweep", "paper", "--quick", "--out", str(out), "--workers", "2"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads((out / "results.json").read_text())
    fit = doc["fit"]
    for name in ("p", "k0", "k1", "k2", "k3", "alpha_crossover"):
        assert set(fit[name]) >= {"value", "stderr", "n"}, name
        assert fit[name]["n"] >= 1
    assert fit["re_sw_exponent"] and all(
        {"alpha", "A_star", "value", "stderr", "n"} <= set(e) for e in fit["re_sw_exponent"]
    )
    assert len(doc["cases"]) == len(presets.preset_cases("paper", quick=True))
    for case in doc["cases"]:
        assert case["hash"] and case["spec"] and case["study"] in presets.STUDIES
    assert doc["provenance"]["version"] and doc["provenance"]["machine"]
    rows = (out / "cases.csv").read_text().splitlines()
    assert len(rows) == 1 + len(doc["cases"])
    for name in ("st_vs_sw", "st_vs_astar", "st_vs_astar_cp", "linearised", "re_vs_sw", "collapse"):
        assert (out / f"{name}.png").stat().st_size > 10000, name
    assert "k0" in p.stdout  # the fit table


@pytest.mark.slow
def test_rerun_computes_only_the_missing_cases(tmp_path):
    cases = small_cases(4)
    first = sweep.run_sweep(cases[:2], tmp_path / "cache", workers=1)
    assert first["provenance"]["computed"] == 2
    again = sweep.run_sweep(cases, tmp_path / "cache", workers=1)
    assert again["provenance"]["computed"] == 2 and again["provenance"]["cached"] == 2
    assert [c["St"] for c in again["cases"][:2]] == [c["St"] for c in first["cases"]]


@pytest.mark.slow
def test_a_failed_case_is_reported_and_left_out_of_the_fits(tmp_path):
    cases = small_cases(3) + small_cases(1, max_periods=2)
    doc = sweep.run_sweep(cases, tmp_path / "cache", workers=1)
    bad = doc["cases"][-1]
    assert bad["converged"] is False and "not steady after 2 periods" in bad["failure"]
    assert doc["fit"]["n_cases"] == 4 and doc["fit"]["n_used"] == 3


def _wait_for(path: Path, timeout: float = 60.0) -> None:
    t = time.monotonic()
    while not path.exists():
        if time.monotonic() - t > timeout:
            raise TimeoutError(f"{path} did not appear")
        time.sleep(0.2)


@pytest.mark.slow
def test_external_dask_cluster_gives_identical_results(tmp_path):
    dask = BIN / "dask"
    if not dask.exists():
        pytest.skip("the dask command line is not installed in this environment")
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ)
    procs = [
        subprocess.Popen(
            [
                str(dask),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
    ]
    try:
        _wait_for(sched_file)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        str(dask),
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    env=env,
                )
            )
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        cases = small_cases(4)
        external = sweep.run_sweep(cases, tmp_path / "ext", scheduler=address)
        embedded = sweep.run_sweep(cases, tmp_path / "emb", workers=2)
        assert external["provenance"]["computed"] == 4
        for a, b in zip(external["cases"], embedded["cases"], strict=True):
            assert a["St"] == b["St"] and a["U"] == b["U"] and a["periods"] == b["periods"]
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.slow
def test_a_killed_sweep_resumes_from_its_cache(tmp_path):
    """Kill the CLI (and its worker processes) once some cases are cached; the rerun computes
    only the rest."""
    specs = [
        {
            "drag": {"cp": 0.01 * (i + 1)},
            "numerics": {"panels": 10, "steps_per_period": 20, "max_periods": 30, "tolerance": 1e-2},
        }
        for i in range(6)
    ]
    sweep_file = tmp_path / "six.json"
    sweep_file.write_text(json.dumps(specs))
    out = tmp_path / "out"
    cmd = [str(BIN / "flexswim"), "sweep", str(sweep_file), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    cache = out / "cache"
    t = time.monotonic()
    while len(list(cache.glob("*.json"))) < 2:
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        assert time.monotonic() - t < 300
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    done_before = len(list(cache.glob("*.json")))
    assert 2 <= done_before < 6
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    prov = json.loads((out / "results.json").read_text())["provenance"]
    assert prov["cached"] == done_before and prov["computed"] == 6 - done_before


def test_p_is_fitted_on_distinct_amplitudes():
    """Vortex-drag cases at several Sw repeat one St per A*: p counts the amplitudes, not copies."""

    def case(a, sw, st):
        return {
            "converged": True,
            "St": st,
            "A_star": a,
            "Re": 1e5,
            "Sw": sw,
            "study": "vortex-drag",
            "spec": {"drag": {"cp": 0.0, "alpha": 0.0}},
        }

    cases = [
        case(a, sw, 0.85 * a * (1 + 0.01 * i)) for i, a in enumerate((0.02, 0.05, 0.08)) for sw in (1e2, 1e5)
    ]
    p = fits.fit_cases(cases)["p"]
    assert p["n"] == 3
    assert p["value"] == pytest.approx(0.85, rel=0.03)


def test_a_partial_spec_merges_into_every_preset_case():
    """`sweep PRESET --spec FILE` semantics: the partial spec's fields replace each case's, the rest of
    each case is kept; a bad value is a ValidationError naming the field."""
    base = presets.preset_cases("paper", quick=True)
    merged = presets.merge_spec(base, {"numerics": {"lattice": "node", "shedding": "point", "panels": 12}})
    assert len(merged) == len(base)
    for (study, spec), (study0, spec0) in zip(merged, base, strict=True):
        assert study == study0
        assert spec.numerics.lattice == "node" and spec.numerics.shedding == "point"
        assert spec.numerics.panels == 12
        assert spec.gait == spec0.gait and spec.drag == spec0.drag and spec.body == spec0.body
        assert spec.numerics.tolerance == spec0.numerics.tolerance
    with pytest.raises(ValidationError, match="numerics.panels"):
        presets.merge_spec(base, {"numerics": {"panels": 2}})
    shipped = json.loads((Path(__file__).parents[3] / "docs" / "paper-scheme.json").read_text())
    assert {s.numerics.shedding for _, s in presets.merge_spec(base, shipped)} == {"point"}


def test_vortex_drag_cases_are_distinct_and_span_the_paper_sw_range():
    """No two vortex-drag cases differ only in viscosity (St cannot depend on it without drag)."""
    cases = presets.preset_cases("vortex-drag")
    amplitudes = [s.gait.amplitude for _, s in cases]
    assert len(set(amplitudes)) == len(cases)
    sw = [
        2 * math.pi * s.gait.frequency * s.gait.amplitude * s.body.length / s.fluid.viscosity
        for _, s in cases
    ]
    assert min(sw) == pytest.approx(1e2) and max(sw) == pytest.approx(1e8)


def test_embedded_workers_compute_below_the_callers_priority():
    # The service's API (and a user's shell) must stay responsive while every core computes: the
    # embedded cluster's workers raise their niceness by WORKER_NICENESS; the caller keeps its own.
    from flexswim.fmu.studies.priority import WORKER_NICENESS
    from flexswim.fmu.studies.sweep import dask_client

    own = os.nice(0)
    client, cluster = dask_client(None, 1)
    try:
        niceness = list(client.run(os.nice, 0).values())
    finally:
        client.close()
        cluster.close()
    assert niceness == [min(own + WORKER_NICENESS, 19)] and os.nice(0) == own


def test_cases_csv_carries_the_towed_fields(tmp_path):
    # A towed case's coefficients (thrust, lift, moment) reach cases.csv; a free case leaves them empty.
    import csv

    from flexswim.fmu.model.results import TOWED_FIELDS
    from flexswim.fmu.model.schema import Spec
    from flexswim.fmu.model.steady import run
    from flexswim.fmu.studies.sweep import write_outputs

    linear = {"numerics": {"method": "linear"}, "gait": {"amplitude": 0.02}}
    towed = run(Spec.model_validate(linear | {"motion": {"type": "towed", "speed": 1.0}})).document()
    free = run(Spec.model_validate(linear)).document()
    write_outputs({"cases": [towed, free], "fit": {}}, tmp_path, figures=False)
    with (tmp_path / "cases.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    for field in TOWED_FIELDS:
        if towed[field] is None:  # undefined (a Froude efficiency where the body takes power): empty
            assert rows[0][field] == "", field
        else:
            assert float(rows[0][field]) == pytest.approx(towed[field], rel=1e-6), field
        assert rows[1][field] == "", field
    assert float(rows[0]["moment_coefficient_amplitude"]) > 0
    assert "moment_coefficient_amplitude" in TOWED_FIELDS


@pytest.mark.slow
def test_the_embedded_clusters_dashboard_is_served():
    # Its URL is logged (flexswim serve, sweeps): it answers with Dask's dashboard, not "install bokeh".
    import httpx
    from flexswim.fmu.studies.sweep import dask_client

    client, cluster = dask_client(None, 1, None, None, cases=1)
    try:
        page = httpx.get(client.dashboard_link, follow_redirects=True, timeout=30)
        assert page.status_code == 200 and "Bokeh" in page.text
        assert "for the dashboard" not in page.text  # distributed's page when bokeh is missing
    finally:
        client.close()
        cluster.close()
