"""A run's wake in motion: the body and its wake vortices (coloured by circulation) in a window that
follows the swimmer, above the speed trace, as a GIF or an MP4.

Two steps, as for the run figure (:mod:`.plots`): a :class:`WakeRecorder` passed to the steady-state
runner (``steady.run(..., observe=recorder)``) keeps a snapshot every ``1/frames_per_period`` of a
beat period (the wake's positions and circulations, the body's stations, the time); :func:`write_animation`
draws them. Each frame shows the same colour scale (the largest |circulation| of the whole run) and a
window of fixed size (WINDOW body lengths behind the head, HEAD_ROOM ahead, +-HALF_HEIGHT across)
centred on the head's lateral mean, so that the wake's growth and drift are what moves.

The same frames can go into an HDF5 time-series file as its wake history (:func:`write_wake_history`,
read back by :func:`read_wake_history`): `simulate --timeseries run.h5 --frames-per-period N`.

Encoders: GIF with matplotlib's Pillow writer (Pillow is matplotlib's own dependency); MP4 (H.264)
with the ffmpeg binary that imageio-ffmpeg ships inside its wheel (no system ffmpeg needed). The
format is the file's extension: .gif or .mp4.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ANIMATION_FORMATS = (".gif", ".mp4")
DEFAULT_FRAMES_PER_PERIOD = 4
WINDOW = 6.0  # body lengths shown behind the head
HEAD_ROOM = 0.6  # body lengths shown ahead of the head
HALF_HEIGHT = 0.75  # body lengths shown on each side
FPS = 12  # frames per second of the file


def animation_format(path: str | Path) -> str:
    """'gif' or 'mp4' from the file's extension; ValueError naming the allowed ones otherwise."""
    ext = Path(path).suffix.lower()
    if ext not in ANIMATION_FORMATS:
        allowed = " or ".join(ANIMATION_FORMATS)
        raise ValueError(
            f"{path}: an animation is a {allowed} file (by the extension), not {ext or 'none'!r}"
        )
    return ext[1:]


@dataclass
class Frame:
    t: float
    x: np.ndarray  # every wake vortex, oldest first [m]
    y: np.ndarray
    gamma: np.ndarray  # [m^2/s]
    body_x: np.ndarray  # the lattice's stations on the spine [m]
    body_y: np.ndarray


@dataclass
class WakeRecorder:
    """Called after every solver step (``observe``); keeps a :class:`Frame` every
    ``steps_per_period // frames_per_period`` steps (at least one step apart): exactly
    ``frames_per_period`` frames a period when it divides steps_per_period, else a few more."""

    frames_per_period: int = DEFAULT_FRAMES_PER_PERIOD
    frames: list[Frame] = field(default_factory=list)
    _steps: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.frames_per_period <= 100:
            raise ValueError(f"frames_per_period: 1 to 100, not {self.frames_per_period}")

    def __call__(self, sim: Any) -> None:
        stride = max(1, sim.spec.numerics.steps_per_period // self.frames_per_period)
        self._steps += 1
        if self._steps % stride:
            return
        w, body = sim.flow.wake, sim.flow.body
        self.frames.append(
            Frame(
                float(sim.t),
                np.array(w.x[: w.n], dtype=float),
                np.array(w.y[: w.n], dtype=float),
                np.array(w.gamma[: w.n], dtype=float),
                np.array(body.x, dtype=float),
                np.array(body.y, dtype=float),
            )
        )


def write_animation(recorder: WakeRecorder, path: str | Path, sim: Any) -> int:
    """Write the recorder's frames of the Simulation ``sim`` to ``path`` (.gif or .mp4), over its
    speed trace; the number of frames written. ValueError if there is none."""
    from matplotlib import animation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fmt = animation_format(path)
    frames = recorder.frames
    if not frames:
        raise ValueError("no frames: the run was stopped before its first frame")
    rec = sim.records()
    t, U, period, length = rec["t"], rec["U"], sim.spec.period, sim.spec.body.length
    lim = max((float(np.abs(f.gamma).max()) for f in frames if f.gamma.size), default=1.0) or 1.0
    fig = Figure(figsize=(8, 4.4), dpi=90, layout="constrained")
    FigureCanvasAgg(fig)
    ax, ax2 = fig.subplots(2, 1, gridspec_kw={"height_ratios": [2.2, 1]})
    sc = ax.scatter([], [], c=[], s=5, cmap="coolwarm", vmin=-lim, vmax=lim)
    (spine,) = ax.plot([], [], "k-", lw=2.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x - x_head [body lengths]")
    ax.set_ylabel("y [body lengths]")
    fig.colorbar(sc, ax=ax, label="circulation [m$^2$/s]", shrink=0.9, pad=0.01)
    title = ax.set_title("")
    ax2.plot(t / period, U, lw=1.0, color="0.4")
    (mark,) = ax2.plot([], [], "o", color="C3")
    ax2.set_xlabel("t / T")
    ax2.set_ylabel("U [m/s]")
    ax2.grid(alpha=0.3)
    y0 = float(np.mean(frames[-1].body_y)) / length

    def draw(k: int) -> tuple:
        f = frames[k]
        head = float(f.body_x.max())
        sc.set_offsets(np.column_stack(((f.x - head) / length, f.y / length)))
        sc.set_array(f.gamma)
        spine.set_data((f.body_x - head) / length, f.body_y / length)
        ax.set_xlim(-WINDOW, HEAD_ROOM)
        ax.set_ylim(y0 - HALF_HEIGHT, y0 + HALF_HEIGHT)
        title.set_text(f"t = {f.t / period:.2f} T, {f.x.size} wake vortices")
        mark.set_data([f.t / period], [float(np.interp(f.t, t, U))])
        return sc, spine, title, mark

    draw(len(frames) - 1)
    fig.canvas.draw()  # the constrained layout once, on the last frame's labels; then kept as it is
    fig.set_layout_engine("none")
    anim = animation.FuncAnimation(fig, draw, frames=len(frames), blit=False)
    if fmt == "gif":
        writer: Any = animation.PillowWriter(fps=FPS)
    else:
        import imageio_ffmpeg
        from matplotlib import rcParams

        rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        writer = animation.FFMpegWriter(fps=FPS, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    anim.save(str(path), writer=writer)
    return len(frames)


# -- the wake history in an HDF5 time-series file --------------------------------------------------
HISTORY_GROUP = "wake_history"


def write_wake_history(path: str | Path, recorder: WakeRecorder) -> int:
    """Append the recorder's frames to the HDF5 time-series file ``path`` (written by
    flexswim.fmu.studies.timeseries) as the group ``wake_history``: ``t`` [s] (one per frame),
    ``offsets`` (frame k's vortices are rows offsets[k]:offsets[k+1]), ``x``, ``y`` [m] and ``gamma``
    [m^2/s] (every frame's vortices, concatenated, oldest first), ``body_x``, ``body_y`` [m] (frames x
    stations); the number of frames written."""
    import h5py

    frames = recorder.frames
    counts = np.array([f.x.size for f in frames], dtype=np.int64)
    offsets = np.concatenate(([0], np.cumsum(counts)))
    with h5py.File(path, "a") as h5:
        if HISTORY_GROUP in h5:
            del h5[HISTORY_GROUP]
        g = h5.create_group(HISTORY_GROUP)
        g.attrs["frames_per_period"] = recorder.frames_per_period
        columns = {
            "t": (np.array([f.t for f in frames], dtype=float), "s"),
            "offsets": (offsets, "1"),
            "x": (np.concatenate([f.x for f in frames]) if frames else np.zeros(0), "m"),
            "y": (np.concatenate([f.y for f in frames]) if frames else np.zeros(0), "m"),
            "gamma": (np.concatenate([f.gamma for f in frames]) if frames else np.zeros(0), "m^2/s"),
            "body_x": (np.array([f.body_x for f in frames], dtype=float), "m"),
            "body_y": (np.array([f.body_y for f in frames], dtype=float), "m"),
        }
        for name, (data, unit) in columns.items():
            g.create_dataset(name, data=data)
            g[name].attrs["unit"] = unit
    return len(frames)


def read_wake_history(path: str | Path) -> list[Frame]:
    """The frames :func:`write_wake_history` wrote into ``path``; ValueError if it holds none."""
    import h5py

    with h5py.File(path, "r") as h5:
        if HISTORY_GROUP not in h5:
            raise ValueError(f"{path}: no wake history (write it with --frames-per-period N)")
        g = h5[HISTORY_GROUP]
        t, offsets = g["t"][()], g["offsets"][()]
        x, y, gamma, bx, by = (g[k][()] for k in ("x", "y", "gamma", "body_x", "body_y"))
    return [
        Frame(float(t[k]), x[a:b], y[a:b], gamma[a:b], bx[k], by[k])
        for k, (a, b) in enumerate(zip(offsets[:-1], offsets[1:], strict=True))
    ]
