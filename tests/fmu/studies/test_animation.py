"""The wake in motion (fmu/studies/animation.py, `flexswim simulate --animate`): GIF and MP4 files read
back, with the frames the run asked for; bad requests refused before the run."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from flexswim.clients.cli import main
from flexswim.fmu.studies.animation import WakeRecorder, animation_format

QUICK = ["--panels", "8", "--steps-per-period", "16", "--wake-cutoff", "2", "--tolerance", "0.01"]


@pytest.mark.slow
@pytest.mark.parametrize("ext", ["gif", "mp4"])
def test_simulate_animate_writes_two_frames_per_period_over_the_run(tmp_path, ext):
    path = tmp_path / f"wake.{ext}"
    cmd = [sys.executable, "-m", "flexswim.clients.cli", "simulate", *QUICK, "--json"]
    p = subprocess.run(
        [*cmd, "--animate", str(path), "--frames-per-period", "2"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    periods = json.loads(p.stdout)["periods"]
    if ext == "gif":
        from PIL import Image

        with Image.open(path) as im:
            frames = im.n_frames
            size = im.size
            im.seek(frames - 1)
            last = np.asarray(im.convert("RGB"))
    else:
        import imageio_ffmpeg

        frames, _seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
        reader = imageio_ffmpeg.read_frames(str(path))
        meta = next(reader)
        size = meta["size"]
        last = None
        for last in reader:  # noqa: B007 - the last frame's bytes
            pass
        last = np.frombuffer(last, np.uint8).reshape(size[1], size[0], 3)
    assert frames == 2 * periods and f"({frames} frames)" in p.stderr
    assert size[0] >= 600 and size[1] >= 300
    # The last frame shows the body and its vortices: dark and coloured pixels on the white page.
    assert (last.min(axis=2) < 60).mean() > 0.002  # the black spine, axes and labels
    red = (last[..., 0] > 150) & (last[..., 2] < 120)
    blue = (last[..., 2] > 150) & (last[..., 0] < 120)
    assert red.sum() > 20 and blue.sum() > 20  # vortices of both signs


def test_the_recorder_keeps_a_frame_every_stride_of_steps():
    class Wake:
        x = y = gamma = np.arange(5.0)
        n = 3

    class Sim:
        class spec:  # noqa: N801 - a stand-in for the Spec's attribute path
            class numerics:  # noqa: N801
                steps_per_period = 20

        flow = type("Flow", (), {"wake": Wake, "body": type("Body", (), {"x": [0.0, 1.0], "y": [0.0, 0.0]})})
        t = 0.0

    rec = WakeRecorder(frames_per_period=4)
    for _ in range(40):
        rec(Sim)
    assert len(rec.frames) == 8 and rec.frames[0].x.tolist() == [0.0, 1.0, 2.0]  # the n live vortices
    with pytest.raises(ValueError, match="frames_per_period: 1 to 100, not 0"):
        WakeRecorder(0)


def test_bad_animation_requests_are_refused_before_the_run(tmp_path, capsys):
    assert animation_format("a/b.MP4") == "mp4"
    assert main(["simulate", *QUICK, "--animate", str(tmp_path / "w.png")]) == 2
    assert "--animate" in capsys.readouterr().err
    assert main(["simulate", "--method", "linear", "--animate", str(tmp_path / "w.gif")]) == 2
    assert "needs the panel method" in capsys.readouterr().err
    assert main(["simulate", *QUICK, "--animate", str(tmp_path / "w.gif"), "--frames-per-period", "0"]) == 2
    assert "--frames-per-period 0: allowed 1 to 100" in capsys.readouterr().err


def test_an_hdf5_time_series_keeps_the_wake_history_asked_for(tmp_path, capsys):
    from flexswim.fmu.studies.animation import read_wake_history
    from flexswim.fmu.studies.timeseries import read_timeseries

    path = tmp_path / "run.h5"
    args = ["simulate", *QUICK, "--json", "--timeseries", str(path), "--frames-per-period", "3"]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    frames = read_wake_history(path)
    steps = 16 // 3  # a frame every 5th of the 16 steps of a period: 3.2 a period, at least 3
    assert len(frames) == doc["periods"] * 16 // steps
    series = read_timeseries(path)[0]
    assert [f.t for f in frames[:3]] == pytest.approx([series["t"][steps * k] for k in (1, 2, 3)])
    # The wake grows: each frame holds at least the vortices of the one before (none are lost).
    counts = [f.x.size for f in frames]
    assert counts == sorted(counts) and counts[-1] > counts[0] > 0
    assert all(f.body_x.size == frames[0].body_x.size for f in frames)
    # Without the option the file has none; and the option alone (no animation, a CSV) is refused.
    assert main(["simulate", *QUICK, "--json", "--timeseries", str(tmp_path / "plain.h5")]) == 0
    with pytest.raises(ValueError, match="no wake history"):
        read_wake_history(tmp_path / "plain.h5")
    capsys.readouterr()
    assert (
        main(["simulate", *QUICK, "--timeseries", str(tmp_path / "a.csv"), "--frames-per-period", "2"]) == 2
    )
    assert "--frames-per-period keeps wake frames" in capsys.readouterr().err
