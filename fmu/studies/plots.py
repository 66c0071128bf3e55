"""Figures of single runs (matplotlib's object API with the Agg canvas: no display, no pyplot state, so
figures may be drawn from several threads at once).

A run's figure is drawn in two steps: :func:`run_plot_data` takes what the figure needs from the
simulation (a JSON-ready dict of a few tens of kB), :func:`draw_run` draws it. The service keeps the
data with the job and draws the PNG only when somebody asks for it.

Formats: PNG, SVG or PDF (FIGURE_FORMATS), by the file's extension (:func:`figure_format`); bytes
and file objects get PNG unless ``fmt`` says otherwise.

The accelerated start. By default the steady-state runner starts a free swimmer at the speed
linear theory predicts, with its axial mass lowered (flexswim.fmu.model.steady, "Accelerated
start"): the first part of the transient is a numerical device, not the swimmer's physical start
from rest. The figure shades that span and names it in the legend, from the result's
``fast_start_periods`` (the runner reports it); only the steady state after it is physical. A result
without it (a cold start, a towed run) has no span.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from flexswim.fmu.model.results import CaseResult
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

# The speed transient is drawn from at most this many samples (evenly thinned, first and last kept).
MAX_SAMPLES = 4000
# File extension -> matplotlib savefig format.
FIGURE_FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}


def figure_format(path: str | Path) -> str:
    """The savefig format of a figure file name, by its extension (case-insensitive): png, svg or
    pdf; ValueError naming the allowed extensions otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in FIGURE_FORMATS:
        raise ValueError(
            f"{path}: unknown figure format {suffix or '(no extension)'!r}; allowed: "
            f"{', '.join(FIGURE_FORMATS)}"
        )
    return FIGURE_FORMATS[suffix]


def _thin(n: int) -> np.ndarray:
    if n <= MAX_SAMPLES:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, MAX_SAMPLES).round().astype(int))


def run_plot_data(result: CaseResult) -> dict:
    """What the run figure needs, from a result with its simulation kept
    (steady.run(keep_simulation=True)): the transient of U and V, the body and the free wake.

    A result with ``fast_start_periods`` (the beat periods of the runner's accelerated start) gives
    ``fast_start`` = {"end": s, "initial_speed": m/s}, drawn as a shaded span; else None.
    """
    sim = result.simulation
    if sim is None:
        raise ValueError("the run figure needs the simulation (a panel run with keep_simulation=True)")
    rec = sim.records()
    keep = _thin(len(rec["t"]))
    w = sim.flow.wake
    a = w.active
    body = sim.flow.body
    return {
        "period": sim.spec.period,
        "t": rec["t"][keep].tolist(),
        "U": rec["U"][keep].tolist(),
        "V": rec["V"][keep].tolist(),
        "St": result.St,
        "periods": result.periods,
        "converged": result.converged,
        "time": sim.t,
        "body": [body.x.tolist(), body.y.tolist()],
        "wake": [w.x[a].tolist(), w.y[a].tolist(), w.gamma[a].tolist()],
        "free_vortices": int(w.n - w.first_active),
        "fast_start": _fast_start(result, rec),
    }


def _fast_start(result: CaseResult, rec: dict) -> dict | None:
    periods = (result.model_extra or {}).get("fast_start_periods")
    if not periods:
        return None
    T = result.simulation.spec.period
    return {"end": float(periods * T), "initial_speed": float(rec["U"][0])}


def draw_run(data: dict, path=None, fmt: str | None = None):
    """Speed transient of the reference point (as the paper's Fig. 1b) and its lateral speed above a
    body/wake snapshot to scale.

    ``path``: a file name (format by its extension, see :func:`figure_format`) or a binary file
    object to write to; None: return the bytes. ``fmt``: png, svg or pdf, overriding the extension
    (default png for bytes and file objects). A ``fast_start`` in data is shaded (see module doc).
    """
    if fmt is None:
        fmt = figure_format(path) if isinstance(path, (str, Path)) else "png"
    if fmt not in FIGURE_FORMATS.values():
        raise ValueError(f"unknown figure format {fmt!r}; allowed: {', '.join(FIGURE_FORMATS.values())}")
    T = data["period"]
    # Top: the forward and the lateral speed (each on its own scale: U's ripple is a small part of U);
    # bottom, the full width: the body and its free wake at the last step, true to scale.
    fig = Figure(figsize=(12, 6.4), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 2, height_ratios=[1.25, 1])
    ax1, axv = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
    ax2 = fig.add_subplot(grid[1, :])
    t = np.asarray(data["t"]) / T
    fast = data.get("fast_start")
    for ax in (ax1, axv):
        if fast:
            ax.axvspan(0.0, fast["end"] / T, color="0.88", zorder=0)
        ax.set_xlabel("t / T (beat periods)")
        ax.grid(alpha=0.3)
    ax1.plot(t, data["U"], lw=1.0, color="C0")
    axv.plot(t, data["V"], lw=0.8, color="C1")
    ax1.set_ylabel("U, forward [m/s]")
    axv.set_ylabel("V, lateral [m/s]")
    st = data.get("St")
    title = f"St = {st:.4f}, " if st else ""
    ax1.set_title(
        f"Speed of the reference point: {title}{data['periods']} periods, converged: {data['converged']}"
    )
    axv.set_title("Lateral speed (recoil) of the reference point")
    if fast:  # the shaded span, defined beneath the figure (a legend would cover the transient)
        fig.get_layout_engine().set(rect=(0, 0.035, 1, 0.965))
        fig.text(
            0.01,
            0.005,
            f"Shaded: the accelerated start (not physical): U0 = {fast['initial_speed']:.3g} m/s from "
            "linear theory and the axial mass lowered; the steady state after it is the result.",
            fontsize="small",
            color="0.3",
        )

    x, y, g = (np.asarray(v, dtype=float) for v in data["wake"])
    lim = float(np.abs(g).max()) if g.size else 1.0
    sc = ax2.scatter(x, y, c=g, s=5, cmap="coolwarm", vmin=-lim, vmax=lim)
    ax2.plot(*data["body"], "k-", lw=2.5)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("x [m] (swimming towards +x)")
    ax2.set_ylabel("y [m]")
    ax2.set_title(
        f"Body and free wake at t = {data['time'] / T:.1f} T ({data['free_vortices']} free vortices, "
        "coloured by circulation)"
    )
    fig.colorbar(sc, ax=ax2, label="circulation [m$^2$/s]", location="right", shrink=0.9, pad=0.01, aspect=12)
    if path is None:
        buf = io.BytesIO()
        fig.savefig(buf, dpi=120, format=fmt)
        return buf.getvalue()
    fig.savefig(path if hasattr(path, "write") else Path(path), dpi=120, format=fmt)
    return path


def plot_run(result: CaseResult, path, fmt: str | None = None):
    """draw_run(run_plot_data(result), path, fmt): the run figure of a result with its simulation kept."""
    return draw_run(run_plot_data(result), path, fmt)
