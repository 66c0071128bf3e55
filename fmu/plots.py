"""Figures of single runs (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_run(result: dict, path):
    """Speed transient of the reference point (as the paper's Fig. 1b) beside a body/wake snapshot.

    ``result`` is a steady-state result with its "simulation" kept (steady.run(keep_simulation=True)).
    ``path``: a file name, or a binary file object (the PNG is written into it). Returns ``path``.
    """
    sim = result["simulation"]
    rec = sim.records()
    T = sim.spec.period
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [1, 1.4]})
    t = rec["t"] / T
    ax1.plot(t, rec["U"], lw=1.0, label="U (forward)")
    ax1.plot(t, rec["V"], lw=0.8, label="V (lateral)")
    ax1.set_xlabel("t / T")
    ax1.set_ylabel("velocity of the reference point [m/s]")
    st = result.get("St")
    title = f"St = {st:.4f}, " if st else ""
    ax1.set_title(f"{title}{result['periods']} periods, converged: {result['converged']}")
    ax1.legend(loc="lower right")
    ax1.grid(alpha=0.3)

    w = sim.flow.wake
    a = w.active
    body = sim.flow._body
    g = w.gamma[a]
    lim = float(np.abs(g).max()) if g.size else 1.0
    sc = ax2.scatter(w.x[a], w.y[a], c=g, s=4, cmap="coolwarm", vmin=-lim, vmax=lim)
    ax2.plot(body.x, body.y, "k-", lw=2.5)
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title(f"body and free wake at t = {sim.t / T:.1f} T ({w.n - w.first_active} free vortices)")
    fig.colorbar(sc, ax=ax2, label="vortex circulation [m$^2$/s]", shrink=0.8)
    fig.tight_layout()
    if not hasattr(path, "write"):
        path = Path(path)
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)
    return path
