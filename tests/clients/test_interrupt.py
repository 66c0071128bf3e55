"""Ctrl-C during `flexswim simulate` (clients/cli/interrupt.py): at any moment, exit 130, no traceback,
and the outputs of the run so far written (the result as JSON, the time series, the figure)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.slow

# A 200-element run that does not reach steady state for minutes (tolerance 1e-9): it is still going
# at each of the moments below, on any machine of this kind.
LONG = ["--panels", "200", "--cp", "0.01", "--tolerance", "1e-9", "--max-periods", "400"]


@pytest.mark.parametrize("after", [1.0, 3.0, 8.0, 12.0])
def test_ctrl_c_at_any_moment_stops_cleanly_and_writes_the_run_so_far(tmp_path, after):
    series, figure = tmp_path / "run.h5", tmp_path / "run.png"
    cmd = [sys.executable, "-m", "flexswim.clients.cli", "simulate", *LONG, "--json"]
    cmd += ["--timeseries", str(series), "--plot", str(figure)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(after)
    assert proc.poll() is None, "the run ended before it was interrupted"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "SystemError" not in err, err[-2000:]
    assert "flexswim: interrupted" in err
    doc = json.loads(out)  # the result so far, one JSON document
    assert doc["interrupted"] is True and doc["converged"] is False
    assert doc["failure"].startswith(f"interrupted after {doc['periods']} complete periods")
    assert series.exists()  # the time series of the steps run (none if interrupted at once)
    from flexswim.fmu.studies.timeseries import read_timeseries

    rows = len(read_timeseries(series)[0]["t"])
    if doc["periods"] >= 1:
        # The complete periods and the steps of the period it was in; the figure of them.
        assert rows >= doc["periods"] * 40 + 1
        assert doc["St"] > 0 and figure.stat().st_size > 10_000
    else:
        assert "cannot write --plot" in err and "interrupted before its first step" in err or figure.exists()


def test_a_second_ctrl_c_quits_at_once(monkeypatch):
    # In this process (the run stops within a step of the first Ctrl-C, too soon to send a second
    # one to a real run): the first sets the request, the second calls os._exit(130).
    from flexswim.clients.cli import interrupt

    exits: list[int] = []
    monkeypatch.setattr(interrupt.os, "_exit", exits.append)
    before = signal.getsignal(signal.SIGINT)
    with interrupt.stop_requests() as requested:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # the handler runs in this (the main) thread, between two bytecodes
        assert requested.is_set() and exits == []
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        assert exits == [130]
    assert signal.getsignal(signal.SIGINT) is before  # the previous handler is back
