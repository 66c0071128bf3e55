"""The command line: one JSON document on stdout, one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest
from flexswim.clients.cli import main

# The result fields README "Result of `simulate`" promises, written out independently of the implementation.
CONTRACT = (
    "St",
    "Re",
    "Sw",
    "A_star",
    "U",
    "thrust",
    "drag",
    "power",
    "power_coefficient",
    "cost_of_transport",
    "periods",
    "converged",
    "residual",
    "spec",
    "version",
)
TOWED = (
    *("thrust_coefficient", "lift_coefficient_amplitude", "froude_efficiency"),
    *("moment_coefficient_amplitude", "moment_coefficient_phase"),
)


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "flexswim.clients.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_towed_simulate_prints_one_json_document_with_the_towed_fields():
    # A steady state is judged only once the wake has reached its cutoff (10 L behind the tail: about 15
    # periods at 0.7 m/s); 40 periods leave a margin over the 19 it takes.
    p = run_cli("simulate", "--towed-speed", "0.7", "--max-periods", "40", "--tolerance", "0.01", "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)  # exactly one document: json.loads refuses trailing data
    for key in (*CONTRACT, *TOWED):
        assert key in doc, key
    assert doc["U"] == pytest.approx(0.7)
    assert doc["St"] == pytest.approx(1.0 * 0.2 / 0.7)
    assert doc["thrust_coefficient"] == pytest.approx(doc["thrust"] / (0.5 * 1000 * 0.7**2))
    assert doc["spec"]["motion"] == {"type": "towed", "speed": 0.7}


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--length", "-1"], "body.length"),
        (["--amplitude", "0.6"], "A*"),
        (["--panels", "3"], "numerics.panels"),
        (["--amplitude", "nan"], "gait.amplitude"),
        (["--heave", "0.1"], "--heave"),
        (["--bogus"], "unrecognized"),
    ],
)
def test_bad_options_exit_2_with_one_line(capsys, args, fragment):
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err


def test_free_simulate_json_has_every_result_field_and_plot_writes_a_png(tmp_path):
    png = tmp_path / "run.png"
    p = run_cli("simulate", "--amplitude", "0.2", "--cp", "0.01", "--json", "--plot", str(png))
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    for key in CONTRACT:
        assert doc[key] is not None, key
    assert doc["converged"] is True and doc["spec"]["drag"]["cp"] == 0.01
    assert doc["St"] == pytest.approx(doc["spec"]["gait"]["frequency"] * 0.2 / doc["U"])
    assert doc["thrust"] == pytest.approx(doc["drag"], rel=0.01)  # steady: thrust balances drag
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
