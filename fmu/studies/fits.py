"""The paper's scaling laws, fitted to steady-state results (docs/MODEL.md, section 7).

Every fitted quantity is reported as ``{"value", "stderr", "n", "range"}``: the estimate, its
standard error (from the residuals of the least-squares fit, or propagated), the number of cases
used, and the range of the data it was fitted on. The functions take plain arrays, so they serve
simulated sweeps and synthetic checks alike.

Equations (St = f A / U, A* = A / L, Re = U L / nu):
- vortex-induced drag only:  St = p A*  (small amplitude, A* < SMALL_AMPLITUDE);
- pressure drag:  St^2 = k2 A*^2 + k1 St A* + k0 C_P + g,  k1 = p - k2 / p; at small amplitude the
  data lie on the line  p St / A* = -k2 + k0 X,  X = p C_P / (A* (St - p A*));
- skin friction (C_P = 0):  St^2 = k2 A*^2 + k1 St A* + k3 (4/3) alpha / sqrt(Re) + g;
- the power law Re ~ Sw^b per (alpha, A*) group (b = 4/3: friction-dominated, 1: vortex drag).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

SMALL_AMPLITUDE = 0.1
MIN_POINTS = 3
# Friction-dominated (the paper's k3 data): the vortex-induced part k2 A*^2 + k1 St A* is under this
# share of St^2, so St^2 = k3 (4/3) alpha / sqrt(Re) holds to that share whatever k1, k2 are.
FRICTION_DOMINATED = 0.1


def _estimate(value: float, stderr: float, n: int, **ranges: tuple[float, float]) -> dict:
    rng = {k: [float(lo), float(hi)] for k, (lo, hi) in ranges.items()}
    return {"value": float(value), "stderr": float(stderr), "n": int(n), "range": rng}


def _span(x: np.ndarray) -> tuple[float, float]:
    return (float(np.min(x)), float(np.max(x))) if x.size else (math.nan, math.nan)


def linear_fit(x: np.ndarray, y: np.ndarray, through_origin: bool = False):
    """Least squares y = a + b x (or y = b x): returns (a, b, se_a, se_b)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = x.size
    # Fewer than MIN_POINTS points leave no (or one) degree of freedom for the error: refused, never
    # reported with a zero or meaningless standard error.
    if n < MIN_POINTS:
        raise ValueError(f"a straight-line fit needs at least {MIN_POINTS} points, got {n}")
    if through_origin:
        b = float(x @ y / (x @ x))
        s2 = float(((y - b * x) ** 2).sum() / (n - 1))
        return 0.0, b, 0.0, math.sqrt(s2 / float(x @ x))
    X = np.column_stack((np.ones(n), x))
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ coef
    s2 = float(resid @ resid / (n - 2))
    cov = s2 * np.linalg.inv(X.T @ X)
    return float(coef[0]), float(coef[1]), math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])


def fit_p(a_star: np.ndarray, st: np.ndarray, small: float = SMALL_AMPLITUDE) -> dict:
    """p of St = p A*, from cases without parasitic drag and A* < small."""
    a_star, st = np.asarray(a_star, float), np.asarray(st, float)
    m = (a_star > 0) & (a_star < small)
    _, p, _, se = linear_fit(a_star[m], st[m], through_origin=True)
    return _estimate(p, se, int(m.sum()), A_star=_span(a_star[m]))


def _pressure_line(a_star, st, cp, p: float, small: float):
    """(mask, X, Y) of the small-amplitude line p St/A* = -k2 + k0 X, X = p C_P / (A* (St - p A*))."""
    m = (a_star > 0) & (a_star < small) & (cp > 0) & (st - p * a_star > 0)
    X = p * cp[m] / (a_star[m] * (st[m] - p * a_star[m]))
    Y = p * st[m] / a_star[m]
    return m, X, Y


def fit_pressure(a_star, st, cp, p: dict, small: float = SMALL_AMPLITUDE) -> dict[str, dict]:
    """k0, k2 (and k1 = p - k2/p) from the small-amplitude line p St/A* = -k2 + k0 X (Eq. 8)."""
    a_star, st, cp = (np.asarray(v, float) for v in (a_star, st, cp))
    pv = p["value"]
    m, X, Y = _pressure_line(a_star, st, cp, pv, small)
    intercept, slope, se_i, se_s = linear_fit(X, Y)
    k2, se_k2 = -intercept, se_i
    k1 = pv - k2 / pv
    # d k1 = (1 + k2 / p^2) d p - d k2 / p  (p and the line fitted on separate data).
    se_k1 = math.hypot((1 + k2 / pv**2) * p["stderr"], se_k2 / pv)
    n = int(m.sum())
    ranges = dict(A_star=_span(a_star[m]), cp=_span(cp[m]))
    return {
        "k0": _estimate(slope, se_s, n, **ranges),
        "k2": _estimate(k2, se_k2, n, **ranges),
        "k1": _estimate(k1, se_k1, n, **ranges),
    }


def pressure_fit_robustness(a_star, st, cp, p: dict, small: float = SMALL_AMPLITUDE) -> dict:
    """How much the Eq. 8 fit of k0, k2 hangs on single cases, and a cross-check that does not.

    - ``leverage``: per case of the line fit, h_i = 1/n + (X_i - mean X)^2 / sum (X - mean X)^2
      (the hat-matrix diagonal; 2/n is its mean, a case above 2 x 2/n dominates the slope), with
      its A*, C_P and the k0, k2 the fit gives without it;
    - ``leave_one_out``: the range of those k0, k2 and their jackknife standard errors,
      sqrt((n - 1)/n sum (k_(i) - mean k_(.))^2);
    - ``direct``: k0, k2 by nonlinear least squares of the small-amplitude closed form of Eq. 7,
      St = [A*(p^2 - k2) + sqrt(A*^2 (k2 + p^2)^2 + 4 k0 p^2 C_P)] / (2p), in St itself (every case
      weighs the same; Eq. 8's transform X grows without bound as St -> p A*, which gives the
      slow, large-C_P cases their leverage), standard errors from the Jacobian.
    """
    from scipy.optimize import least_squares

    a_star, st, cp = (np.asarray(v, float) for v in (a_star, st, cp))
    pv = p["value"]
    m, X, Y = _pressure_line(a_star, st, cp, pv, small)
    n = int(m.sum())
    if n < MIN_POINTS + 1:
        raise ValueError(f"leave-one-out needs at least {MIN_POINTS + 1} points, got {n}")
    dx = X - X.mean()
    lev = 1.0 / n + dx**2 / float(dx @ dx)
    loo = []
    for i in range(n):
        keep = np.arange(n) != i
        icpt, slope, _, _ = linear_fit(X[keep], Y[keep])
        loo.append((slope, -icpt))
    loo = np.asarray(loo)
    jack = np.sqrt((n - 1) / n * ((loo - loo.mean(axis=0)) ** 2).sum(axis=0))
    a, s, c = a_star[m], st[m], cp[m]
    k = fit_pressure(a_star, st, cp, p, small)

    def residual(q: np.ndarray) -> np.ndarray:
        return st_pressure_prediction(a, c, pv, q[0], q[1]) - s

    sol = least_squares(residual, x0=[k["k0"]["value"], k["k2"]["value"]])
    dof = max(n - 2, 1)
    s2 = float(sol.fun @ sol.fun) / dof
    cov = s2 * np.linalg.pinv(sol.jac.T @ sol.jac)
    ranges = dict(A_star=_span(a), cp=_span(c))
    return {
        "leverage": [
            {
                "A_star": float(ai),
                "cp": float(ci),
                "h": float(hi),
                "k0_without": float(l0),
                "k2_without": float(l2),
            }
            for ai, ci, hi, (l0, l2) in zip(a, c, lev, loo, strict=True)
        ],
        "leverage_mean": 2.0 / n,
        "leave_one_out": {
            "k0": {
                "min": float(loo[:, 0].min()),
                "max": float(loo[:, 0].max()),
                "jackknife_stderr": float(jack[0]),
            },
            "k2": {
                "min": float(loo[:, 1].min()),
                "max": float(loo[:, 1].max()),
                "jackknife_stderr": float(jack[1]),
            },
        },
        "direct": {
            "k0": _estimate(sol.x[0], math.sqrt(cov[0, 0]), n, **ranges),
            "k2": _estimate(sol.x[1], math.sqrt(cov[1, 1]), n, **ranges),
            "rms_relative_error": float(np.sqrt(np.mean((sol.fun / s) ** 2))),
        },
    }


def remainder_g(a_star, st, cp, alpha, re, k: dict[str, dict]) -> np.ndarray:
    """g = St^2 - k2 A*^2 - k1 St A* - k0 C_P - k3 (4/3) alpha / sqrt(Re) (k3 optional)."""
    a_star, st, cp, alpha, re = (np.asarray(v, float) for v in (a_star, st, cp, alpha, re))
    g = st**2 - _vortex_part(a_star, st, k) - k["k0"]["value"] * cp
    if "k3" in k:
        with np.errstate(divide="ignore", invalid="ignore"):
            friction = np.where(alpha > 0, (4.0 / 3.0) * alpha / np.sqrt(re), 0.0)
        g = g - k["k3"]["value"] * friction
    return g


def _vortex_part(a_star: np.ndarray, st: np.ndarray, k: dict[str, dict]) -> np.ndarray:
    """The vortex-induced part of St^2 in the laws: k2 A*^2 + k1 St A*."""
    return k["k2"]["value"] * a_star**2 + k["k1"]["value"] * st * a_star


def _k3_through_origin(y, m, a_star, alpha, re) -> dict:
    """k3 of y = k3 (4/3) alpha / sqrt(Re) through the origin, on the cases of mask m."""
    x = (4.0 / 3.0) * alpha[m] / np.sqrt(re[m])
    _, k3, _, se = linear_fit(x, y[m], through_origin=True)
    return _estimate(k3, se, int(m.sum()), A_star=_span(a_star[m]), alpha=_span(alpha[m]), Re=_span(re[m]))


def fit_k3(a_star, st, alpha, re, k: dict[str, dict], small: float | None = None) -> dict:
    """k3 of St^2 - k2 A*^2 - k1 St A* = k3 (4/3) alpha / sqrt(Re), C_P = 0 cases with alpha > 0.

    All amplitudes by default (the skin-friction study has A* = 0.025 and 0.2); ``small`` restricts
    the fit to A* < small. A cross-check of :func:`fit_k3_dominated` that needs k1 and k2.
    """
    a_star, st, alpha, re = (np.asarray(v, float) for v in (a_star, st, alpha, re))
    m = (alpha > 0) & (re > 0)
    if small is not None:
        m &= a_star < small
    return _k3_through_origin(st**2 - _vortex_part(a_star, st, k), m, a_star, alpha, re)


def fit_k3_dominated(a_star, st, alpha, re, k: dict[str, dict], share: float = FRICTION_DOMINATED) -> dict:
    """k3 as the paper fits it: on the skin-friction-dominated cases, where St^2 = k3 (4/3) alpha /
    sqrt(Re) (the limit St = 2 sqrt(k3 alpha / 3) Re^(-1/4)), through the origin.

    A case is friction-dominated when its vortex-induced part |k2 A*^2 + k1 St A*| is below ``share``
    of St^2 (k1, k2 from the pressure-drag fit only decide which cases qualify; the fitted k3 does
    not use them, so it carries their error only through that choice).
    """
    a_star, st, alpha, re = (np.asarray(v, float) for v in (a_star, st, alpha, re))
    m = (alpha > 0) & (re > 0) & (np.abs(_vortex_part(a_star, st, k)) < share * st**2)
    return _k3_through_origin(st**2, m, a_star, alpha, re)


def fit_power_law(sw, re) -> dict:
    """b of Re ~ Sw^b (log-log least squares)."""
    sw, re = np.asarray(sw, float), np.asarray(re, float)
    m = (sw > 0) & (re > 0)
    _, b, _, se = linear_fit(np.log(sw[m]), np.log(re[m]))
    return _estimate(b, se, int(m.sum()), Sw=_span(sw[m]), Re=_span(re[m]))


def st_pressure_prediction(a_star, cp, p: float, k0: float, k2: float):
    """Small-amplitude closed form: St = [A*(p^2 - k2) + sqrt(A*^2 (k2 + p^2)^2 + 4 k0 p^2 C_P)] / (2p)."""
    a_star, cp = np.asarray(a_star, float), np.asarray(cp, float)
    return (a_star * (p * p - k2) + np.sqrt(a_star**2 * (k2 + p * p) ** 2 + 4 * k0 * p * p * cp)) / (2 * p)


def st_friction_prediction(a_star, alpha, re, k1: float, k2: float, k3: float):
    """The positive root of St^2 - k1 A* St - (k2 A*^2 + k3 (4/3) alpha / sqrt(Re)) = 0:

        St = 0.5 (k1 A* + sqrt(k1^2 A*^2 + 4 (k2 A*^2 + k3 (4/3) alpha / sqrt(Re)))),

    which is the usual 0.5 k1 A* (1 + sqrt(1 + 4 k2/k1^2 + 16 alpha k3 / (3 sqrt(Re) k1^2 A*^2)))
    when k1 > 0, and stays valid when the fitted k1 is negative.
    """
    a_star, alpha, re = (np.asarray(v, float) for v in (a_star, alpha, re))
    rest = k2 * a_star**2 + k3 * (4.0 / 3.0) * alpha / np.sqrt(re)
    return 0.5 * (k1 * a_star + np.sqrt(k1**2 * a_star**2 + 4.0 * rest))


def friction_limit(alpha, re, k3: float):
    """Friction-dominated limit St = 2 sqrt(k3 alpha / 3) Re^(-1/4)."""
    return 2 * np.sqrt(k3 * np.asarray(alpha, float) / 3) * np.asarray(re, float) ** -0.25


def alpha_crossover(k1: float, k2: float, k3: float, a_star: float = 0.2, re: float = 3000.0) -> float:
    """alpha above which skin friction dominates: its term k3 (4/3) alpha / sqrt(Re) in St^2 exceeds
    the vortex-induced part k2 A*^2 + k1 St A*, with St from the closed form at that alpha."""

    def excess(alpha: float) -> float:
        st = float(st_friction_prediction(a_star, alpha, re, k1, k2, k3))
        return k3 * (4 / 3) * alpha / math.sqrt(re) - (k2 * a_star**2 + k1 * st * a_star)

    lo, hi = 1e-6, 1.0
    while excess(hi) < 0:
        hi *= 2
        if hi > 1e9:
            return math.inf
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if excess(mid) < 0:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


def group_by(keys: Sequence[tuple], *columns: np.ndarray) -> dict[tuple, list[np.ndarray]]:
    """Split columns by a key per row (e.g. (alpha, A*)), keys in first-seen order."""
    out: dict[tuple, list[int]] = {}
    for i, k in enumerate(keys):
        out.setdefault(k, []).append(i)
    return {k: [np.asarray(c)[idx] for c in columns] for k, idx in out.items()}


# -- fitting ---------------------------------------------------------------------------------------
def fit_columns(cases: list[dict]) -> dict[str, np.ndarray]:
    """The converged cases with an St as columns (St, A_star, Re, Sw, cp, alpha, study, ...): what the
    fits select from, each study by its label."""
    ok = [c for c in cases if c.get("converged") and c.get("St")]
    col = {
        "St": [c["St"] for c in ok],
        "A_star": [c["A_star"] for c in ok],
        "Re": [c["Re"] for c in ok],
        "Sw": [c["Sw"] for c in ok],
        "cp": [c["spec"]["drag"]["cp"] for c in ok],
        "alpha": [c["spec"]["drag"]["alpha"] for c in ok],
    }
    out = {k: np.asarray(v, float) for k, v in col.items()}
    out["study"] = np.asarray([c["study"] for c in ok])
    return out


def fit_cases(cases: list[dict]) -> dict:
    """The scaling-law fits (docs/MODEL.md, section 7) on the converged cases of each study; each
    fit says its n. A case labelled "mixed" (C_P > 0 and alpha > 0) is in none of them."""
    c = fit_columns(cases)
    fit: dict[str, Any] = {"n_cases": len(cases), "n_used": int(c["St"].size), "notes": []}
    vd = c["study"] == "vortex-drag"
    pd = c["study"] == "pressure-drag"
    sf = c["study"] == "skin-friction"

    def attempt(name: str, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except (ValueError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
            fit["notes"].append(f"{name}: not fitted ({exc})")
            return None

    # Without drag St does not depend on Sw, so the vortex-drag cases at one A* repeat one value:
    # fit p on the mean per A* (n = distinct amplitudes), not on the copies.
    groups = group_by([(round(float(a), 9),) for a in c["A_star"][vd]], c["A_star"][vd], c["St"][vd])
    a_vd = np.array([g[0].mean() for g in groups.values()])
    st_vd = np.array([g[1].mean() for g in groups.values()])
    if not vd.any() and pd.any():  # the pressure-drag laws rest on p, which only the vortex-drag cases give
        fit["notes"].append(
            "p: not fitted: there are no vortex-drag cases (C_P = 0, alpha = 0); k0, k1 and k2 need p from "
            "them: run the vortex-drag study too (`flexswim sweep paper`, or a sweep file with both)"
        )
        p = None
    else:
        p = attempt("p", lambda: fit_p(a_vd, st_vd))
    if p:
        fit["p"] = p
        k = attempt("k0/k1/k2", lambda: fit_pressure(c["A_star"][pd], c["St"][pd], c["cp"][pd], p))
        if k:
            fit.update(k)
            g = remainder_g(
                c["A_star"][pd], c["St"][pd], c["cp"][pd], 0 * c["cp"][pd], 1 + 0 * c["cp"][pd], k
            )
            fit["g_over_st2"] = [
                {"A_star": float(a), "cp": float(cp), "value": float(v)}
                for a, cp, v in zip(c["A_star"][pd], c["cp"][pd], g / c["St"][pd] ** 2, strict=True)
            ]
            pred = st_pressure_prediction(
                c["A_star"][pd], c["cp"][pd], p["value"], k["k0"]["value"], k["k2"]["value"]
            )
            small = c["A_star"][pd] < SMALL_AMPLITUDE
            if small.any():
                rel = np.abs(pred[small] / c["St"][pd][small] - 1)
                fit["pressure_prediction_error"] = {
                    "max": float(rel.max()),
                    "mean": float(rel.mean()),
                    "n": int(small.sum()),
                }
            robust = attempt(
                "k0/k2 robustness",
                lambda: pressure_fit_robustness(c["A_star"][pd], c["St"][pd], c["cp"][pd], p),
            )
            if robust:
                fit["pressure_fit_robustness"] = robust
            if sf.any():
                sfc = (c["A_star"][sf], c["St"][sf], c["alpha"][sf], c["Re"][sf], k)
                k3_all = attempt("k3_all_cases", lambda: fit_k3(*sfc))
                if k3_all:
                    fit["k3_all_cases"] = k3_all
                k3 = attempt("k3", lambda: fit_k3_dominated(*sfc))
                if k3:
                    fit["k3"] = k3
                    k1, k2 = k["k1"]["value"], k["k2"]["value"]
                    ac = alpha_crossover(k1, k2, k3["value"])
                    hi = alpha_crossover(k1, k2, k3["value"] + k3["stderr"])
                    lo = alpha_crossover(k1, k2, max(k3["value"] - k3["stderr"], 1e-12))
                    fit["alpha_crossover"] = {
                        "value": ac,
                        "stderr": 0.5 * abs(lo - hi),
                        "n": k3["n"],
                        "at": {"A_star": 0.2, "Re": 3000.0},
                    }
                    pred = st_friction_prediction(
                        c["A_star"][sf], c["alpha"][sf], c["Re"][sf], k1, k2, k3["value"]
                    )
                    rel = np.abs(pred / c["St"][sf] - 1)
                    fit["friction_prediction_error"] = {
                        "max": float(rel.max()),
                        "mean": float(rel.mean()),
                        "n": int(sf.sum()),
                    }
    if sf.any():
        keys = [(float(a), round(float(s), 6)) for a, s in zip(c["alpha"][sf], c["A_star"][sf], strict=True)]
        groups = group_by(keys, c["Sw"][sf], c["Re"][sf])
        exps = []
        for (alpha, a_star), (sw, re) in groups.items():
            e = attempt(
                f"re_sw_exponent alpha={alpha} A*={a_star}", lambda sw=sw, re=re: fit_power_law(sw, re)
            )
            if e:
                exps.append({"alpha": alpha, "A_star": a_star, **e})
        fit["re_sw_exponent"] = exps
    return fit


def fit_table(fit: dict) -> str:
    """A plain-text table of the fitted coefficients."""
    rows = ["quantity            value        stderr      n   range"]
    for name in ("p", "k0", "k1", "k2", "k3", "k3_all_cases", "alpha_crossover"):
        if name in fit:
            f = fit[name]
            rng = "; ".join(f"{k} {v[0]:.3g}..{v[1]:.3g}" for k, v in f.get("range", {}).items())
            rows.append(f"{name:18s} {f['value']:12.5g} {f['stderr']:12.3g} {f['n']:4d}   {rng}")
    direct = (fit.get("pressure_fit_robustness") or {}).get("direct") or {}
    for name in ("k0", "k2"):
        if name in direct:
            f = direct[name]
            rows.append(f"{name + ' (Eq. 7 fit)':18s} {f['value']:12.5g} {f['stderr']:12.3g} {f['n']:4d}")
    loo = (fit.get("pressure_fit_robustness") or {}).get("leave_one_out") or {}
    for name, r in loo.items():
        spread = f"{r['min']:.5g}..{r['max']:.5g}"
        rows.append(f"{name + ' leave-one-out':18s} {spread:>25s} jackknife se {r['jackknife_stderr']:.3g}")
    for e in fit.get("re_sw_exponent", []):
        label = f"Re~Sw^b a={e['alpha']:g} A*={e['A_star']:g}"
        rows.append(f"{label:18s} {e['value']:12.5g} {e['stderr']:12.3g} {e['n']:4d}")
    for note in fit.get("notes", []):
        rows.append(f"note: {note}")
    return "\n".join(rows)
