"""The command line's rough edges: bad output paths and formats are refused before any run (one line,
exit code 2, no traceback), a result survives a failed figure, sweep-file errors name the key or
the case, a result document works as --spec, `jobs` has a header, the table has units, a tethered
swimmer is reported as a thrust, figures follow their extension and mark the accelerated start
(the progress estimate is the runner's: tests/fmu/model/test_progress.py). Runs are linear theory
or stubbed, except three short panel runs (10 panels, T/16)."""

from __future__ import annotations

import contextlib
import io
import json

import matplotlib
import pytest
from flexswim.clients import client as client_module
from flexswim.clients.cli import local, main
from flexswim.fmu.model import steady
from flexswim.fmu.model.results import CaseResult
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.studies import plots, sweep

PANEL = ["--panels", "10", "--steps-per-period", "16", "--max-periods", "40", "--tolerance", "0.01"]


def cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def assert_usage_error(rc: int, out: str, err: str, *fragments: str) -> None:
    """Exit 2, nothing on stdout, one line on stderr that names every fragment, no traceback."""
    assert rc == 2, (rc, err)
    assert out == "" and err.count("\n") == 1 and err.startswith("flexswim: ") and "Traceback" not in err
    for f in fragments:
        assert f in err, (f, err)


@pytest.fixture
def no_run(monkeypatch):
    """Fail the test if a simulation or a sweep starts: the refusals must come before."""

    def boom(*args, **kwargs):
        raise AssertionError("the run started")

    monkeypatch.setattr(steady, "run", boom)
    monkeypatch.setattr(sweep, "run_sweep", boom)


# -- simulate: outputs checked first, the result never lost --------------------------------------------
@pytest.mark.parametrize(
    "argv, fragments",
    [
        (["--plot", "/nonexistent/x.png"], ["--plot", "/nonexistent", "does not exist"]),
        (["--timeseries", "/nonexistent/x.csv"], ["--timeseries", "does not exist"]),
        (
            ["--timeseries", "/proc/x.csv"],
            ["--timeseries", "cannot write into the folder /proc", "takes no new files"],
        ),
        (["--plot", "x.gif"], ["--plot x.gif", "allowed: .png, .svg, .pdf"]),
        (["--plot", "x"], ["(no extension)"]),
        (["--timeseries", "x.txt"], ["--timeseries x.txt", "allowed: .csv, .h5, .hdf5"]),
        (["--plot", "same.png", "--timeseries", "same.png"], ["--timeseries same.png", "allowed"]),
        (["--method", "linear", "--plot", "x.png"], ["--plot needs the panel method"]),
    ],
)
def test_bad_outputs_are_refused_before_the_run(no_run, tmp_path, monkeypatch, argv, fragments):
    monkeypatch.chdir(tmp_path)
    assert_usage_error(*cli("simulate", "--json", *argv), *fragments)


def test_the_plot_path_must_not_be_a_folder_and_two_outputs_must_differ(no_run, tmp_path):
    assert_usage_error(*cli("simulate", "--plot", str(tmp_path)), "allowed")  # no extension
    folder = tmp_path / "d.png"
    folder.mkdir()
    assert_usage_error(*cli("simulate", "--plot", str(folder)), "is a folder")
    # Two valid names for one file: the second output would overwrite the first.
    from flexswim.clients.cli.errors import UsageError
    from flexswim.clients.cli.outputs import check_distinct

    with pytest.raises(UsageError, match="the same file as --plot"):
        check_distinct({"--plot": tmp_path / "x", "--timeseries": tmp_path / "." / "x"})


def test_a_figure_that_fails_after_the_run_keeps_the_json(monkeypatch, tmp_path):
    # A stub run (converged) and a figure that cannot be written: the JSON is still printed, whole,
    # and the failure is one line on stderr with exit code 1 (the run itself was fine).
    spec = Spec()
    canned = {"St": 0.2, "U": 1.0, "converged": True, "spec": spec.model_dump(mode="json")}

    def stub_run(*args, **kwargs):
        result = CaseResult(**canned)
        result._simulation = object()  # kept: the figure is attempted
        return result

    monkeypatch.setattr(steady, "run", stub_run)

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "plot_run", disk_full)
    rc, out, err = cli("simulate", "--json", "--plot", str(tmp_path / "x.png"))
    assert rc == 1
    doc = json.loads(out)
    assert doc == canned
    assert err.count("\n") == 1 and "cannot write --plot" in err and "No space left" in err


# -- sweep: its folder and its file ------------------------------------------------------------------
def test_sweep_into_an_unwritable_folder_is_one_line(no_run, tmp_path):
    assert_usage_error(*cli("sweep", "vortex-drag", "--quick", "--out", "/proc/nope"), "--out /proc/nope")
    file = tmp_path / "f"
    file.write_text("")
    assert_usage_error(*cli("sweep", "vortex-drag", "--quick", "--out", str(file)), "not a folder")


@pytest.mark.parametrize("command", ["sweep", "serve"])
@pytest.mark.parametrize("value", ["-1", "0", "x"])
def test_a_worker_count_below_one_is_refused_not_waited_on(no_run, command, value):
    # -1 used to start a cluster of no worker and wait for one forever; 0 silently meant all cores.
    argv = ["sweep", "vortex-drag", "--quick"] if command == "sweep" else ["serve"]
    assert_usage_error(*cli(*argv, "--workers", value), "--workers", "whole number >= 1", value)


@pytest.mark.parametrize(
    "doc, fragments",
    [
        (
            {"base": {}, "grid": {"gait.amplitude": 0.1}},
            ["grid 'gait.amplitude'", "expected a list", "[0.1]"],
        ),
        ({"base": {}, "grid": {"gait.amplitude": []}}, ["grid 'gait.amplitude'", "empty"]),
        ({"base": {"gait": 5}, "grid": {"gait.amplitude": [0.1]}}, ["grid key 'gait.amplitude'", "int"]),
        ({"cases": [{}, {"gait": {"amplitude": -1}}]}, ["case 1:", "gait.amplitude"]),
        ([{}, {}, {"numerics": {"panels": 2}}], ["case 2:", "numerics.panels"]),
        (
            {"base": {}, "grid": {"gait.amplitude": [0.1, 0.2], "drag.cp": [0.01, -1]}},
            ["case 1 (gait.amplitude=0.1, drag.cp=-1):", "drag.cp"],
        ),
        ({"cases": [{}, 3]}, ["case 1:", "expected a spec"]),
        ({"cases": [{}], "bogus": 1}, ["unknown top-level key 'bogus'"]),
        ({"base": {}, "grid": {"drag.cp": [0.0]}, "cases": []}, ["unknown top-level key"]),
        ({"bogus": []}, ["a sweep file holds", "bogus"]),
        ({"cases": [{"bogus": 1}]}, ["case 0:", "bogus"]),
        # An empty sweep: 0 cases locally while the service answered 422; now refused alike.
        ({"cases": []}, ["no cases", "at least one"]),
        ([], ["no cases", "at least one"]),
        # "grid": {} was told it is not an object.
        ({"base": {}, "grid": {}}, ["grid: the object is empty", "no cases"]),
    ],
)
def test_sweep_file_errors_name_the_key_or_the_case(no_run, tmp_path, doc, fragments):
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(doc))
    assert_usage_error(*cli("sweep", str(path), "--out", str(tmp_path / "out")), str(path), *fragments)


# -- spec files --------------------------------------------------------------------------------------
def test_an_unknown_top_level_key_in_a_spec_file_is_named(no_run, tmp_path):
    path = tmp_path / "spec.json"
    path.write_text(json.dumps({"gait": {"amplitude": 0.1}, "bogus": 1}))
    assert_usage_error(*cli("simulate", "--spec", str(path)), "unknown top-level key 'bogus'", "gait, body")


def test_a_result_document_works_as_spec(tmp_path):
    rc, out, _ = cli("simulate", "--method", "linear", "--amplitude", "0.1", "--cp", "0.01", "--json")
    assert rc == 0
    path = tmp_path / "result.json"
    path.write_text(out)
    rc, again, err = cli("simulate", "--spec", str(path), "--json")
    assert rc == 0 and "using its 'spec' member" in err
    assert json.loads(again)["spec"] == json.loads(out)["spec"]
    # An option still overrides what the file says.
    rc, changed, _ = cli("simulate", "--spec", str(path), "--amplitude", "0.05", "--json")
    assert json.loads(changed)["spec"]["gait"]["amplitude"] == 0.05


def test_a_sweep_results_file_as_spec_gets_a_clear_message(no_run, tmp_path):
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"cases": [], "fit": {}}))
    assert_usage_error(*cli("simulate", "--spec", str(path)), "sweep's results file", "one case's spec")


# -- jobs --------------------------------------------------------------------------------------------
class FakeClient:
    """Stands in for flexswim.clients.client.Client: a service with the given jobs."""

    jobs: list = []

    def __init__(self, url, api_key=None):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def list(self, status=None, limit=50, offset=0):
        return [j for j in self.jobs if status is None or j.status == status][offset : offset + limit]


def test_jobs_prints_a_header_and_says_no_jobs_for_an_empty_list(monkeypatch):
    monkeypatch.setattr(client_module, "Client", FakeClient)
    monkeypatch.setattr(FakeClient, "jobs", [])
    rc, out, err = cli("jobs")
    assert rc == 0 and err == ""
    header, line = out.splitlines()
    assert header.split() == ["ID", "KIND", "STATUS", "PROGRESS", "CREATED"] and line == "no jobs"
    rc, out, _ = cli("jobs", "--status", "failed", "--offset", "5")
    assert out.splitlines()[1] == "no jobs with status failed at offset 5"


def test_jobs_rows_line_up_under_the_header(monkeypatch):
    jobs = [
        client_module.Job(
            id="a1b2c3", kind="simulation", status="running", progress=0.5, created_at="2026-01-01"
        ),
        client_module.Job(id="d4", kind="sweep", status="queued", progress=0.0, created_at="2026-01-02"),
    ]
    monkeypatch.setattr(client_module, "Client", FakeClient)
    monkeypatch.setattr(FakeClient, "jobs", jobs)
    rc, out, _ = cli("jobs")
    header, *rows = out.splitlines()
    assert rc == 0 and len(rows) == 2 and rows[0].startswith("a1b2c3  simulation running")
    cells = [("simulation", "running", "2026-01-01"), ("sweep", "queued", "2026-01-02")]
    for row, values in zip(rows, cells, strict=True):  # each cell starts under its column's title
        for title, value in zip(("KIND", "STATUS", "CREATED"), values, strict=True):
            assert row.index(value) == header.index(title), (row, title)
    assert "50.0%" in rows[0]


# -- the plain table -----------------------------------------------------------------------------------
def test_plain_simulate_output_shows_units():
    rc, out, _ = cli("simulate", "--method", "linear", "--cp", "0.01")
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines()}
    assert rc == 0
    assert rows["U"][-1] == "[m/s]" and rows["thrust"][-1] == "[N/m]" and rows["drag"][-1] == "[N/m]"
    assert len(rows["St"]) == 1 and len(rows["periods"]) == 1  # numbers without a unit get none


# -- a tethered swimmer ------------------------------------------------------------------------------
def test_a_tethered_swimmer_is_reported_as_a_mean_thrust_not_as_stationary_noise():
    # Towed at 0 m/s with the default tolerance: the statistical judgement stops it after 40 periods
    # (its mean thrust, 21.94 N/m, has a standard error of 6.6 % over the last 20). The runner's words
    # would be "stationary but noisy: the mean of the last 20 periods, ..." with no quantity named.
    # At the default 20 elements and T/40 (2 s): with 10 elements and T/16, the quarter lattice's wake,
    # which stays near a tethered body, came back onto it and the run failed after 21 periods
    # ("non-finite flow solution"); the node lattice ran there.
    rc, out, _ = cli("simulate", "--towed-speed", "0", "--max-periods", "100", "--json")
    doc = json.loads(out)
    assert rc == 1 and not doc["converged"] and doc["U"] == 0 and doc["St"] is None
    assert doc["failure"].startswith("tethered: the mean thrust") and "N/m" in doc["failure"]
    assert "stationary but noisy" not in doc["failure"] and f"{doc['thrust']:.4g} N/m" in doc["failure"]
    assert "mean thrust" in doc["note"] and "no speed" in doc["note"]


def test_explain_tethered_leaves_other_results_alone():
    free = {"spec": Spec().model_dump(mode="json"), "thrust": 0.1, "converged": False, "failure": "x"}
    assert local.explain_tethered(dict(free)) == free
    towed = Spec.model_validate({"motion": {"type": "towed", "speed": 0.5}}).model_dump(mode="json")
    doc = {"spec": towed, "thrust": 1.0, "converged": True, "failure": None}
    assert local.explain_tethered(dict(doc)) == doc
    tethered = Spec.model_validate({"motion": {"type": "towed", "speed": 0.0}}).model_dump(mode="json")
    doc = {"spec": tethered, "thrust": 2.0, "converged": True, "failure": None, "averaged_periods": 1}
    out = local.explain_tethered(dict(doc))
    assert out["failure"] is None and "2 N/m over the last 1 period;" in out["note"]


# -- figures -------------------------------------------------------------------------------------------
DATA = {
    "period": 1.0,
    "t": [0.0, 0.5, 1.0, 1.5, 2.0],
    "U": [0.9, 1.0, 1.0, 1.0, 1.0],
    "V": [0.0, 0.1, 0.0, -0.1, 0.0],
    "St": 0.2,
    "periods": 2,
    "converged": True,
    "time": 2.0,
    "body": [[0.0, 1.0], [0.0, 0.0]],
    "wake": [[-0.5, -1.0], [0.1, -0.1], [0.01, -0.01]],
    "free_vortices": 2,
}
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "svg": b"<?xml", "pdf": b"%PDF"}


@pytest.mark.parametrize("ext", ["png", "svg", "pdf", "SVG"])
def test_a_figure_is_written_in_the_format_of_its_extension(tmp_path, ext):
    path = tmp_path / f"run.{ext}"
    plots.draw_run(DATA, path)
    assert path.read_bytes().startswith(MAGIC[ext.lower()])
    assert plots.draw_run(DATA).startswith(MAGIC["png"])  # bytes: PNG, as the service serves
    assert plots.draw_run(DATA, fmt="svg").startswith(MAGIC["svg"])


def test_the_accelerated_start_is_shaded_and_named(tmp_path):
    marked = DATA | {"fast_start": {"end": 1.0, "initial_speed": 0.9}}
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text as text, to find it
        plots.draw_run(marked, tmp_path / "fast.svg")
        plots.draw_run(DATA, tmp_path / "plain.svg")
    assert "accelerated start (not physical)" in (tmp_path / "fast.svg").read_text()
    assert "accelerated start" not in (tmp_path / "plain.svg").read_text()


def test_the_cli_figure_shades_where_the_fast_start_ended(monkeypatch, tmp_path):
    # What cmd_simulate hands the figure: the result, whose fast_start_periods (the runner's) give
    # the shaded span; a cold start has none.
    seen = {}

    def plot_run(result, path, fmt):
        periods = (result.model_extra or {}).get("fast_start_periods", 0)
        seen.update(periods=periods, fmt=fmt, data=plots.run_plot_data(result))

    monkeypatch.setattr(plots, "plot_run", plot_run)
    rc, out, _ = cli("simulate", *PANEL, "--plot", str(tmp_path / "a.pdf"), "--json")
    assert rc == 0 and seen["fmt"] == "pdf" and seen["periods"] > 0
    doc = json.loads(out)
    assert 0 < seen["periods"] < doc["periods"] and doc["fast_start_periods"] == seen["periods"]
    assert seen["data"]["fast_start"]["end"] == pytest.approx(seen["periods"] * 1.0)  # f = 1 Hz
    rc, _, _ = cli("simulate", *PANEL, "--plot", str(tmp_path / "b.png"), "--cold-start", "--json")
    assert seen["periods"] == 0 and seen["data"]["fast_start"] is None


def test_zero_amplitude_is_answered_at_once_and_asked_outputs_are_refused(tmp_path):
    # A free swimmer that does not beat stays at rest: the answer is immediate (no run), and a figure or
    # time series asked for is one error line each (nothing was simulated), the result printed all the same.
    png, csv = tmp_path / "run.png", tmp_path / "run.csv"
    rc, out, err = cli(
        "simulate", "--amplitude", "0", "--cp", "0.01", "--json", "--plot", str(png), "--timeseries", str(csv)
    )
    doc = json.loads(out)
    assert rc == 1 and doc["converged"] and doc["U"] == 0 and doc["periods"] == 0 and doc["St"] is None
    assert "stays at rest" in doc["note"]
    lines = err.strip().splitlines()
    errors = [ln.removeprefix("flexswim: error: ") for ln in lines if ln.startswith("flexswim: error: ")]
    assert [e.split(": ", 1)[0] for e in errors] == [
        f"cannot write --plot {png}",
        f"cannot write --timeseries {csv}",
    ], err
    assert all("nothing was simulated" in e for e in errors)
    assert not png.exists() and not csv.exists() and "Traceback" not in err


def test_help_ranges_are_the_real_limits_and_one_refusal_names_them():
    # The amplitude's help said "<= 5.0"; 0.9 was refused as "A* <= 0.5", then 0.5 as "the spine needs
    # amplitude < 0.3126 m": three tries. The help and the first refusal now name the joint limits.
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as exit_:
        main(["simulate", "--help"])
    assert exit_.value.code == 0
    flat = " ".join(out.getvalue().split())
    assert "A* = A/L <= 0.5" in flat and "0.3126 m at the default L, wavelength and epsilon" in flat
    assert "default None" not in flat and "default null" in flat  # the wavelength: JSON's word
    rc, out, err = cli("simulate", "--amplitude", "0.9")
    assert rc == 2 and "A* <= 0.5" in err and "amplitude < 0.3126 m" in err


def test_human_output_has_no_python_reprs():
    # "St None" and "converged True" were Python's words in the table.
    rc, out, _ = cli("simulate", "--amplitude", "0")
    rows = {line.split()[0]: " ".join(line.split()[1:]) for line in out.splitlines()}
    assert rc == 0 and rows["St"] == "undefined" and rows["converged"] == "yes"
    assert not any(word in out.split() for word in ("None", "True", "False"))
