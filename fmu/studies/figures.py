"""Figures of a sweep, in the spirit of Gross et al., "Drag analysis with a self-propelled flexible
swimmer" (Phys. Rev. Fluids): matplotlib, Agg backend, PNG files.

``sweep_figures(cases, fit, out_dir)`` takes the case results of a sweep (dicts with "St", "Re", "Sw",
"A_star", "U", "converged", "spec", optionally "study") and the fitted constants (as written by the
analysis, see fmu/analysis.py) and writes every figure whose data exist. Only converged cases with a
Strouhal number are plotted; None and NaN values are left out. All quantities on the axes are
dimensionless (St = f A / U, A* = A / L, Re = U L / nu, Sw = 2 pi f A L / nu, C_P, alpha).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402

from .fits import SMALL_AMPLITUDE, remainder_g, st_pressure_prediction  # noqa: E402
from .presets import study_of  # noqa: E402

DPI = 120
MAP_POINTS = 12  # st_map interpolates (filled contours) only between at least this many cases
FIGSIZE = (7.0, 5.0)
MARKERS = "os^Dv<>p"
VORTEX, PRESSURE, FRICTION = "vortex-drag", "pressure-drag", "skin-friction"


# --- data ------------------------------------------------------------------------------------------


def _num(value) -> float:
    """A float, or NaN for None and anything that is not a number."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _drag(case: dict) -> tuple[float, float]:
    """(C_P, alpha) of a case's spec; NaN where missing."""
    drag = (case.get("spec") or {}).get("drag") or {}
    return _num(drag.get("cp", 0.0)), _num(drag.get("alpha", 0.0))


def _table(cases: list[dict], study: str) -> dict:
    """Columns St, Re, Sw, A_star, U, cp, alpha of the usable cases of one study; ``unconverged``: the
    same columns of its cases that did not converge but have a Strouhal number (the mean of their last
    periods; drawn hollow where a figure shows them, never fitted); and ``note``: how many of its cases
    are left out of the figures (not converged, or without a Strouhal number)."""
    mine = [c for c in cases if study_of(c) == study]
    has_st = [c for c in mine if c.get("St") is not None and math.isfinite(_num(c["St"]))]
    rows = [c for c in has_st if c.get("converged")]
    left = len(mine) - len(rows)
    note = f"{left} of the study's {len(mine)} cases not shown: not converged or without St" if left else ""
    unconverged = _columns([c for c in has_st if not c.get("converged")])
    return _columns(rows) | {"note": note, "unconverged": unconverged, "n_cases": len(mine)}


def _columns(rows: list[dict]) -> dict:
    cols = {
        key: np.array([_num(c.get(key)) for c in rows], float) for key in ("St", "Re", "Sw", "A_star", "U")
    }
    drag = np.array([_drag(c) for c in rows], float).reshape(-1, 2)
    cols["cp"], cols["alpha"] = drag[:, 0], drag[:, 1]
    return cols


def study_tables(cases: list[dict]) -> dict[str, dict]:
    """The columns each study's figures draw, by study (:func:`presets.study_of` decides, as for the
    fits; a mixed case, with both C_P > 0 and alpha > 0, is in none)."""
    return {s: _table(cases, s) for s in (VORTEX, PRESSURE, FRICTION)}


def _finite(*arrays: np.ndarray) -> np.ndarray:
    """Mask of the rows where every array is finite."""
    mask = np.ones(arrays[0].shape, bool)
    for a in arrays:
        mask &= np.isfinite(a)
    return mask


def _groups(keys: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """(key, row mask) per distinct key, in increasing order."""
    return [(k, keys == k) for k in np.unique(keys)]


def _value(fit: dict, name: str) -> float | None:
    """fit[name]["value"] as a float, None when missing or not finite."""
    entry = fit.get(name)
    if not isinstance(entry, dict):
        return None
    v = _num(entry.get("value"))
    return v if math.isfinite(v) else None


def _stderr(fit: dict, name: str) -> float:
    return _num((fit.get(name) or {}).get("stderr"))


def _pm(fit: dict, name: str, label: str) -> str:
    """'label = value ± stderr' (stderr left out when unknown)."""
    v, se = _value(fit, name), _stderr(fit, name)
    return f"{label} = {v:.3f} ± {se:.3f}" if math.isfinite(se) else f"{label} = {v:.3f}"


# --- saving ----------------------------------------------------------------------------------------


def _axes(title: str, xlabel: str, ylabel: str):
    """A new figure with one titled, labelled, gridded axes."""
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    return fig, ax


def _decade_label(v: float, _pos=None) -> str:
    k = round(math.log10(v)) if v > 0 else 0
    return f"$10^{{{k}}}$" if v > 0 and math.isclose(v, 10.0**k, rel_tol=1e-9) else ""


def _plain_log_labels(ax) -> None:
    """Log axes labelled in one style per axis: 0.01, 0.1, 1, 1000 while every decade shown lies in
    [1e-3, 1e5) (minor labels 2 and 5 when under 2 decades), else 10^k for all of them (not 1000
    beside 1e+06)."""
    for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        if axis.get_scale() != "log":
            continue
        if lo > 0 and (lo < 1e-3 or hi >= 1e5):
            axis.set_major_formatter(FuncFormatter(_decade_label))
            axis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
            continue
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        few = lo > 0 and hi / lo < 100

        def minor(v, _, few=few):
            lead = round(v / 10 ** math.floor(math.log10(v) + 1e-9)) if v > 0 else 0
            return f"{v:g}" if few and lead in (2, 5) else ""

        axis.set_minor_formatter(FuncFormatter(minor))


def _save(fig, out_dir: Path, name: str, legend: bool = True, note: str = "") -> Path:
    """Legend (when the axes have labelled artists), tight layout, PNG at DPI; closes the figure.
    ``note``: a line beneath the axes (the cases left out of the figure)."""
    ax = fig.axes[0]
    _plain_log_labels(ax)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", loc="best")
    fig.tight_layout(rect=(0, 0.045, 1, 1) if note else None)
    if note:
        fig.text(0.01, 0.012, note, fontsize="small", color="0.3")
    path = out_dir / name
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


# --- figures ---------------------------------------------------------------------------------------


def _st_vs_sw(d: dict, out_dir: Path) -> Path | None:
    """Vortex-induced drag only: St against the swimming number Sw (log x), one series per A*. St
    independent of Sw at fixed A* shows that the thrust balances the vortex-induced drag alone."""
    m = _finite(d["St"], d["Sw"], d["A_star"]) & (d["Sw"] > 0)
    if not m.any():
        return None
    fig, ax = _axes("Vortex-induced drag: St against Sw", "Sw = 2π f A L / ν", "St = f A / U")
    for a, g in _groups(np.round(d["A_star"][m], 4)):
        sw, st = d["Sw"][m][g], d["St"][m][g]
        order = np.argsort(sw)
        ax.plot(sw[order], st[order], "o-", ms=5, lw=0.8, label=f"A* = {a:g}")
    ax.set_xscale("log")
    ax.set_ylim(bottom=0.0)
    return _save(fig, out_dir, "st_vs_sw.png", note=d["note"])


def _st_vs_astar(d: dict, fit: dict, out_dir: Path) -> Path | None:
    """Vortex-induced drag only: St against A*, with the small-amplitude law St = p A* (dashed)."""
    m = _finite(d["St"], d["A_star"])
    if not m.any():
        return None
    fig, ax = _axes("Vortex-induced drag: St against A*", "A* = A / L", "St = f A / U")
    a, st = d["A_star"][m], d["St"][m]
    used = a < SMALL_AMPLITUDE
    ax.plot(a[used], st[used], "o", ms=6, color="C0", label=f"simulations (fitted: A* < {SMALL_AMPLITUDE:g})")
    if (~used).any():
        ax.plot(a[~used], st[~used], "o", ms=6, mfc="none", mec="C0", label="simulations (not in the fit)")
    p = _value(fit, "p")
    if p is not None:
        a = np.linspace(0.0, SMALL_AMPLITUDE, 50)
        ax.plot(a, p * a, "k--", lw=1.2, label=f"St = p A*, {_pm(fit, 'p', 'p')}")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    return _save(fig, out_dir, "st_vs_astar.png", note=d["note"])


def _st_vs_astar_cp(d: dict, fit: dict, out_dir: Path) -> Path | None:
    """Pressure drag: St against A*, one series per C_P, with the closed-form small-amplitude
    prediction St(A*, C_P) from p, k0, k2 (thin line, same colour)."""
    m = _finite(d["St"], d["A_star"], d["cp"])
    if not m.any():
        return None
    fig, ax = _axes("Pressure drag: St against A* per $C_P$", "A* = A / L", "St = f A / U")
    p, k0, k2 = (_value(fit, k) for k in ("p", "k0", "k2"))
    a = np.linspace(0.0, 0.3, 100)
    for cp, g in _groups(np.round(d["cp"][m], 6)):
        av, st = d["A_star"][m][g], d["St"][m][g]
        order = np.argsort(av)
        (line,) = ax.plot(av[order], st[order], "o", ms=6, label=f"$C_P$ = {cp:g}")
        if None not in (p, k0, k2):
            inside = a <= SMALL_AMPLITUDE
            pred = st_pressure_prediction(a, cp, p, k0, k2)
            ax.plot(a[inside], pred[inside], "-", lw=0.8, color=line.get_color())
            ax.plot(a[~inside], pred[~inside], ":", lw=0.9, color=line.get_color())
    if None not in (p, k0, k2):
        ax.plot(
            [], [], "k-", lw=0.8, label=f"small-amplitude prediction (fitted on A* < {SMALL_AMPLITUDE:g})"
        )
        ax.plot([], [], "k:", lw=0.9, label="the same, extrapolated")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    return _save(fig, out_dir, "st_vs_astar_cp.png", note=d["note"])


def _st_map(d: dict, out_dir: Path) -> Path | None:
    """Pressure drag: St as a colour map over (A*, C_P), log C_P axis; filled contours when the cases
    make a grid (at least MAP_POINTS distinct points, 3 distinct values of each), triangulated in
    (A*, log C_P), the cases as dots; else the cases alone, each labelled with its St."""
    m = _finite(d["St"], d["A_star"], d["cp"]) & (d["cp"] > 0)
    if not m.any():
        return None
    a, cp, st = d["A_star"][m], d["cp"][m], d["St"][m]
    fig, ax = _axes(
        "Pressure drag: St over (A*, $C_P$) (dots: the cases)",
        "A* = A / L",
        "$C_P$ (pressure drag coefficient)",
    )
    mappable = None
    pos, inverse = np.unique(np.column_stack((np.round(a, 8), np.round(cp, 10))), axis=0, return_inverse=True)
    grid = len(np.unique(pos[:, 0])) >= 3 and len(np.unique(pos[:, 1])) >= 3
    if len(pos) >= MAP_POINTS and grid and np.ptp(st) > 0:
        # one value per distinct position (the mean of repeats), triangulated in (A*, log C_P)
        st_pos = np.bincount(inverse.ravel(), weights=st) / np.bincount(inverse.ravel())
        try:
            tri = Triangulation(pos[:, 0], np.log10(pos[:, 1]))
            tri = Triangulation(pos[:, 0], pos[:, 1], tri.triangles)
            mappable = ax.tricontourf(tri, st_pos, levels=12, cmap="viridis")
        except (ValueError, RuntimeError):  # degenerate (e.g. collinear) points: dots only
            mappable = None
    if mappable is None:  # too few points to draw contours between: the cases, each with its St
        mappable = ax.scatter(a, cp, c=st, cmap="viridis", s=60, edgecolors="k", linewidths=0.5)
        for x, y, v in zip(a, cp, st, strict=True):
            ax.annotate(f"{v:.3g}", (x, y), textcoords="offset points", xytext=(6, 4), fontsize="x-small")
    else:
        ax.plot(a, cp, "o", ms=5, mfc="white", mec="k", mew=0.8)
    ax.set_yscale("log")
    # 5 % padding (the contours would set the limits to the points' hull, halving the edge dots)
    pad_x = 0.05 * (a.max() - a.min()) or 0.05 * a.max() or 0.01
    pad_y = (cp.max() / cp.min()) ** 0.05 if cp.max() > cp.min() else 1.2
    ax.set_xlim(a.min() - pad_x, a.max() + pad_x)
    ax.set_ylim(cp.min() / pad_y, cp.max() * pad_y)
    fig.colorbar(mappable, ax=ax, label="St = f A / U")
    return _save(fig, out_dir, "st_map.png", legend=False, note=d["note"])  # the colour bar is the legend


def _linearised(d: dict, fit: dict, out_dir: Path) -> Path | None:
    """Pressure drag at small amplitude: p St / A* against X = p C_P / (A* (St - p A*)), on which the
    data lie on the line -k2 + k0 X (slope k0, intercept -k2)."""
    p = _value(fit, "p")
    if p is None:
        return None
    a, st, cp = d["A_star"], d["St"], d["cp"]
    m = _finite(a, st, cp) & (a > 0) & (a < SMALL_AMPLITUDE) & (cp > 0)
    m[m] &= st[m] - p * a[m] > 0
    if not m.any():
        return None
    a, st, cp = a[m], st[m], cp[m]
    x = p * cp / (a * (st - p * a))
    y = p * st / a
    fig, ax = _axes(
        f"Pressure drag, linearised (A* < {SMALL_AMPLITUDE:g})", "X = p $C_P$ / (A* (St - p A*))", "p St / A*"
    )
    for c, g in _groups(np.round(cp, 6)):
        ax.plot(x[g], y[g], "o", ms=6, label=f"$C_P$ = {c:g}")
    k0, k2 = _value(fit, "k0"), _value(fit, "k2")
    if k0 is not None and k2 is not None:
        xs = np.linspace(0.0, 1.05 * float(x.max()), 50)
        ax.plot(
            xs,
            -k2 + k0 * xs,
            "k--",
            lw=1.2,
            label=f"-k2 + k0 X ({_pm(fit, 'k0', 'k0')}, {_pm(fit, 'k2', 'k2')})",
        )
    ax.set_xlim(left=0.0)
    return _save(fig, out_dir, "linearised.png", note=d["note"])


def _g_over_st2(d: dict, fit: dict, out_dir: Path) -> Path | None:
    """Pressure drag: the remainder g = St^2 - k2 A*^2 - k1 St A* - k0 C_P relative to St^2, against
    A*, one series per C_P: small where the quadratic law holds, growing with amplitude."""
    k = {name: fit[name] for name in ("k0", "k1", "k2") if _value(fit, name) is not None}
    if len(k) < 3:
        return None
    m = _finite(d["St"], d["A_star"], d["cp"]) & (d["St"] != 0)
    if not m.any():
        return None
    a, st, cp = d["A_star"][m], d["St"][m], d["cp"][m]
    ratio = remainder_g(a, st, cp, np.zeros_like(a), np.ones_like(a), k) / st**2
    fig, ax = _axes(
        "Pressure drag: remainder of the quadratic law\ng = St² − k2 A*² − k1 St A* − k0 $C_P$",
        "A* = A / L",
        "g / St²",
    )
    ax.axhline(0.0, color="k", lw=0.8)
    for c, g in _groups(np.round(cp, 6)):
        order = np.argsort(a[g])
        ax.plot(a[g][order], ratio[g][order], "o-", ms=5, lw=0.8, label=f"$C_P$ = {c:g}")
    ax.set_xlim(left=0.0)
    finite = ratio[np.isfinite(ratio)]
    if finite.size:  # at least +-0.05: round-off around an exact law is not drawn as a signal
        ax.set_ylim(min(1.15 * float(finite.min()), -0.05), max(1.15 * float(finite.max()), 0.05))
    return _save(fig, out_dir, "g_over_st2.png", note=d["note"])


def _exponent_label(fit: dict, alpha: float, a_star: float) -> str:
    """', b = value ± stderr' from fit["re_sw_exponent"] for the (alpha, A*) group, or ''."""
    for e in fit.get("re_sw_exponent") or []:
        if not isinstance(e, dict):
            continue
        if math.isclose(_num(e.get("alpha")), alpha, rel_tol=1e-6) and math.isclose(
            _num(e.get("A_star")), a_star, rel_tol=1e-4
        ):
            v, se = _num(e.get("value")), _num(e.get("stderr"))
            if math.isfinite(v):
                return f", b = {v:.3f} ± {se:.3f}" if math.isfinite(se) else f", b = {v:.3f}"
    return ""


def _re_vs_sw(d: dict, fit: dict, out_dir: Path) -> Path | None:
    """Skin friction: Re against Sw (log-log) per (alpha, A*), with the power laws Re ~ Sw^(4/3)
    (friction-dominated) and Re ~ Sw (vortex-induced drag) through the data's geometric centre."""
    re, sw, a, alpha = d["Re"], d["Sw"], d["A_star"], d["alpha"]
    m = _finite(re, sw, a, alpha) & (re > 0) & (sw > 0)
    if not m.any():
        return None
    re, sw, a, alpha = re[m], sw[m], a[m], alpha[m]
    fig, ax = _axes(
        "Skin friction: Re against Sw (b: the fitted exponent of Re ∝ Sw$^b$)",
        "Sw = 2π f A L / ν",
        "Re = U L / ν",
    )
    keys = [(round(float(al), 6), round(float(x), 4)) for al, x in zip(alpha, a, strict=True)]
    for i, key in enumerate(sorted(set(keys))):
        g = np.array([k == key for k in keys])
        order = np.argsort(sw[g])
        label = f"α = {key[0]:g}, A* = {key[1]:g}{_exponent_label(fit, *key)}"
        marker = MARKERS[i % len(MARKERS)]
        ax.plot(sw[g][order], re[g][order], marker, ms=7, mfc="none", mew=1.2, label=label)
    x0, y0 = math.exp(float(np.mean(np.log(sw)))), math.exp(float(np.mean(np.log(re))))
    xs = (
        np.geomspace(float(sw.min()), float(sw.max()), 50)
        if sw.max() > sw.min()
        else np.array([x0 / 2, x0 * 2])
    )
    ax.plot(xs, y0 * (xs / x0) ** (4 / 3), "k--", lw=1.0, label="Re ∝ Sw$^{4/3}$ (skin friction)")
    ax.plot(xs, y0 * (xs / x0), "k:", lw=1.2, label="Re ∝ Sw (vortex-induced drag)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    # Beside the axes: a legend of a dozen series inside them would hide points.
    fig.set_size_inches(FIGSIZE[0] + 3.2, FIGSIZE[1])
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return _save(fig, out_dir, "re_vs_sw.png", legend=False, note=d["note"])


def _collapse_xy(d: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, St / A*, A*, alpha) of a study table's usable rows, x = sqrt(4/3) alpha^(1/2) Re^(-1/4) / A*."""
    st, re, a, alpha = d["St"], d["Re"], d["A_star"], d["alpha"]
    m = _finite(st, re, a, alpha) & (re > 0) & (a > 0) & (alpha > 0) & (st > 0)
    st, re, a, alpha = st[m], re[m], a[m], alpha[m]
    return math.sqrt(4 / 3) * np.sqrt(alpha) * re**-0.25 / a, st / a, a, alpha


def master_curve(x, k1: float, k2: float, k3: float):
    """Eq. 11 on the collapse's axes: St^2 = k2 A*^2 + k1 St A* + k3 (4/3) alpha / sqrt(Re) divided by
    A*^2 is y^2 = k2 + k1 y + k3 x^2 for y = St / A*, x = sqrt(4/3) alpha^(1/2) Re^(-1/4) / A*, so
    y = (k1 + sqrt(k1^2 + 4 k2 + 4 k3 x^2)) / 2: one curve for every A* and alpha (g left out), from
    p = (k1 + sqrt(k1^2 + 4 k2)) / 2 at x = 0 to the friction limit sqrt(k3) x."""
    x = np.asarray(x, float)
    return 0.5 * (k1 + np.sqrt(k1 * k1 + 4 * k2 + 4 * k3 * x * x))


def _collapse(d: dict, fit: dict, out_dir: Path) -> Path | None:
    """Skin friction: St / A* against x = sqrt(4/3) alpha^(1/2) Re^(-1/4) / A* (log-log), colour per
    alpha, marker per A*, the cases that did not converge hollow (the mean of their last periods). Eq.
    11 (:func:`master_curve`) with the fitted k1, k2 and k3 of every case (``k3_all_cases``), and its
    friction-dominated limit St / A* = sqrt(k3) x with the paper's k3 fit."""
    x, y, a, alpha = _collapse_xy(d)
    xu, yu, au, alphau = _collapse_xy(d["unconverged"])
    if not x.size and not xu.size:
        return None
    fig, ax = _axes(
        "Skin friction: collapse", r"$\sqrt{4/3}\;\alpha^{1/2}\,\mathrm{Re}^{-1/4}\,/\,A^*$", "St / A*"
    )
    alphas = np.unique(np.round(np.concatenate((alpha, alphau)), 6))
    amps = np.unique(np.round(np.concatenate((a, au)), 6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, al in enumerate(alphas):
        c = colours[i % len(colours)]
        for j, am in enumerate(amps):
            mk = MARKERS[j % len(MARKERS)]
            g = (np.round(alpha, 6) == al) & (np.round(a, 6) == am)
            ax.plot(x[g], y[g], mk, color=c, ms=5, ls="none")
            gu = (np.round(alphau, 6) == al) & (np.round(au, 6) == am)
            ax.plot(xu[gu], yu[gu], mk, color=c, mfc="none", ms=5, ls="none")
        ax.plot([], [], "o", color=c, ls="none", label=f"α = {al:g}")
    for j, am in enumerate(amps):
        ax.plot([], [], MARKERS[j % len(MARKERS)], color="0.4", ls="none", label=f"A* = {am:g}")
    if xu.size:
        ax.plot([], [], "o", color="0.4", mfc="none", ls="none", label="not converged")
    every = np.concatenate((x, xu))
    xs = np.geomspace(float(every.min()), float(every.max()), 80) if every.max() > every.min() else every[:1]
    k1, k2 = _value(fit, "k1"), _value(fit, "k2")
    k3_all = _value(fit, "k3_all_cases")
    if k1 is not None and k2 is not None and k3_all is not None and k3_all > 0:
        label = f"Eq. 11, {_pm(fit, 'k3_all_cases', 'k3')} (all)"
        ax.plot(xs, master_curve(xs, k1, k2, k3_all), "k-", lw=1.0, label=label)
    k3 = _value(fit, "k3")
    if k3 is not None and k3 > 0:
        ax.plot(xs, math.sqrt(k3) * xs, "k--", lw=1.0, label=f"limit √k3 x, {_pm(fit, 'k3', 'k3')}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    n, hollow, without = d["n_cases"], int(xu.size), d["n_cases"] - int(x.size) - int(xu.size)
    ax.legend(fontsize="small", loc="upper left", ncols=2)  # the data run from lower left to upper right
    parts = [f"{hollow} of the study's {n} cases did not converge: hollow, not fitted"] if hollow else []
    if without:
        parts.append(f"{without} without a finite St and Re not shown")
    return _save(fig, out_dir, "collapse.png", legend=False, note="; ".join(parts))


def sweep_figures(cases: list[dict], fit: dict, out_dir: str | Path) -> list[Path]:
    """Write the sweep's figures into out_dir (created) and return their paths.

    st_vs_sw.png, st_vs_astar.png (vortex-induced drag), st_vs_astar_cp.png, st_map.png, linearised.png,
    g_over_st2.png (pressure drag), re_vs_sw.png, collapse.png (skin friction); each only when its
    cases (and the fitted constants it needs) exist.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fit = fit or {}
    tables = study_tables(cases)
    vortex, pressure, friction = (tables[s] for s in (VORTEX, PRESSURE, FRICTION))
    written = [
        _st_vs_sw(vortex, out),
        _st_vs_astar(vortex, fit, out),
        _st_vs_astar_cp(pressure, fit, out),
        _st_map(pressure, out),
        _linearised(pressure, fit, out),
        _g_over_st2(pressure, fit, out),
        _re_vs_sw(friction, fit, out),
        _collapse(friction, fit, out),
    ]
    return [p for p in written if p is not None]
