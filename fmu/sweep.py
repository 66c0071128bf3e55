"""Parameter sweeps: the paper's three studies as presets, user grids, parallel runs on Dask, a
content-addressed cache of case results, the scaling-law fits and the output files.

A sweep is a list of (study, Spec). Each case runs :func:`fmu.steady.run` in a Dask worker (an
embedded LocalCluster by default, one single-threaded worker process per core; or an existing
cluster given by its scheduler address). Results are cached on disk under the case's content
hash (validated spec + model version): rerunning an interrupted or repeated sweep computes only
what is missing. A case that fails (no convergence, non-finite state, a worker that died) is
kept in the results with its reason and left out of the fits.

Presets (MODEL.md section 6): ``vortex-drag`` (no parasitic drag, A* in [0.01, 0.3], Sw in
[1e2, 1e8] through the viscosity), ``pressure-drag`` (C_P in [0.001, 0.1], alpha = 0, M = 100 kg/m,
L = 1 m, f = 1 Hz), ``skin-friction`` (C_P = 0, alpha in {1, 2, 4, 8, 16}, A* in {0.025, 0.2},
Sw in [1e1, 1e4] through the frequency, M = 0.08 kg/m, L = 0.08 m, tolerance 5e-3) and ``paper``
(all three).
``quick`` shrinks each grid and loosens the numerics (for tests and a first look).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import platform
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from . import analysis as an
from .schema import Spec
from .steady import RESULT_FIELDS

STUDIES = ("vortex-drag", "pressure-drag", "skin-friction")
PRESETS = (*STUDIES, "paper")
Progress = Callable[[int, int, str], None]

# The laminar runs at small amplitude and low Re keep fluctuating by ~0.1-1 % from period to period
# (their speed is a small difference of wake-driven forces): St is asked to 0.5 % there.
SKIN_FRICTION_TOLERANCE = 5e-3
# Quick runs: coarse numerics, loose tolerance. Same physics, so the numbers are indicative only.
_QUICK_NUMERICS = {"panels": 10, "steps_per_period": 20, "max_periods": 40, "tolerance": 1e-2}


def _spec(study: str, amplitude_star: float, quick: bool, **fields: Any) -> tuple[str, Spec]:
    L = fields.pop("length", 1.0)
    numerics = dict(_QUICK_NUMERICS if quick else {})
    if "tolerance" in fields:
        tol = fields.pop("tolerance")
        numerics["tolerance"] = max(tol, numerics.get("tolerance", 0.0))
    data: dict[str, Any] = {
        "gait": {"amplitude": amplitude_star * L, "frequency": fields.pop("frequency", 1.0)},
        "body": {"length": L, "mass": fields.pop("mass", 100.0)},
        "fluid": {"viscosity": fields.pop("viscosity", 1e-6)},
        "drag": {"cp": fields.pop("cp", 0.0), "alpha": fields.pop("alpha", 0.0)},
        "numerics": numerics,
    }
    if fields:
        raise TypeError(f"unknown preset fields {sorted(fields)}")
    return study, Spec.model_validate(data)


def preset_cases(name: str, quick: bool = False) -> list[tuple[str, Spec]]:
    """The (study, spec) list of a preset; ValueError naming the allowed presets otherwise."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; allowed: {', '.join(PRESETS)}")
    if name == "paper":
        return [c for s in STUDIES for c in preset_cases(s, quick)]
    cases = []
    if name == "vortex-drag":
        a_stars = [0.05, 0.2] if quick else [0.01, 0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.25, 0.3]
        sws = [1e2, 1e6] if quick else [1e2, 1e5, 1e8]
        for a, sw in itertools.product(a_stars, sws):
            nu = 2 * math.pi * 1.0 * a * 1.0 * 1.0 / sw  # Sw = omega A L / nu, L = 1 m, f = 1 Hz
            cases.append(_spec(name, a, quick, viscosity=nu))
    elif name == "pressure-drag":
        cps = [0.003, 0.03] if quick else [0.001, 0.003, 0.01, 0.03, 0.1]
        a_stars = [0.05, 0.08, 0.2] if quick else [0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.25, 0.3]
        for cp, a in itertools.product(cps, a_stars):
            cases.append(_spec(name, a, quick, cp=cp))
    else:  # skin-friction: laminar setup, Sw through the frequency
        L, nu = 0.08, 1e-6
        alphas = [1.0, 16.0] if quick else [1.0, 2.0, 4.0, 8.0, 16.0]
        sws = [1e2, 1e3, 1e4] if quick else [1e1, 1e2, 1e3, 1e4]
        for alpha, a, sw in itertools.product(alphas, [0.025, 0.2], sws):
            f = sw * nu / (2 * math.pi * a * L * L)
            cases.append(
                _spec(
                    name,
                    a,
                    quick,
                    length=L,
                    mass=0.08,
                    alpha=alpha,
                    frequency=f,
                    viscosity=nu,
                    tolerance=SKIN_FRICTION_TOLERANCE,
                )
            )
    return cases


def _set_path(data: dict, path: str, value: Any) -> None:
    keys = path.split(".")
    for k in keys[:-1]:
        data = data.setdefault(k, {})
    data[keys[-1]] = value


def load_sweep_file(path: str | Path) -> list[tuple[str | None, Spec]]:
    """A user sweep from JSON: a list of specs, {"cases": [spec, ...]}, or a grid
    {"base": spec, "grid": {"gait.amplitude": [...], "drag.cp": [...]}} (all combinations)."""
    doc = json.loads(Path(path).read_text())
    if isinstance(doc, list):
        specs = doc
    elif isinstance(doc, dict) and "cases" in doc:
        specs = doc["cases"]
    elif isinstance(doc, dict) and "grid" in doc:
        grid = doc["grid"]
        if not isinstance(grid, dict) or not grid:
            raise ValueError("grid: expected an object of 'section.field': [values]")
        specs = []
        for combo in itertools.product(*grid.values()):
            data = json.loads(json.dumps(doc.get("base", {})))
            for key, value in zip(grid, combo, strict=True):
                _set_path(data, key, value)
            specs.append(data)
    else:
        raise ValueError("a sweep file holds a list of specs, {'cases': [...]} or {'base': ..., 'grid': ...}")
    return [(None, Spec.model_validate(s)) for s in specs]


def classify(spec: Spec) -> str:
    """The study a user case belongs to, from its drag coefficients."""
    if spec.drag.alpha > 0:
        return "skin-friction"
    return "pressure-drag" if spec.drag.cp > 0 else "vortex-drag"


# -- running ---------------------------------------------------------------------------------------
def run_case(spec_json: str) -> dict:
    """Run one case to steady state (in a worker). Never raises: failures are results."""
    from .steady import run

    t = time.perf_counter()
    try:
        spec = Spec.model_validate_json(spec_json)
        return run(spec)
    except Exception as exc:  # a worker must report, not crash
        return {
            "converged": False,
            "failure": f"{type(exc).__name__}: {exc}",
            "wall_time": time.perf_counter() - t,
        }


class ResultCache:
    """Case results on disk, one JSON file per content hash (validated spec + model version)."""

    def __init__(self, directory: str | Path):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)

    def _path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def get(self, key: str) -> dict | None:
        try:
            return json.loads(self._path(key).read_text())
        except (OSError, json.JSONDecodeError):
            return None

    def put(self, key: str, result: dict) -> None:
        tmp = self._path(key).with_suffix(".tmp")
        tmp.write_text(json.dumps(result, allow_nan=False))
        tmp.replace(self._path(key))  # atomic: an interrupted write leaves no half file


def _client(scheduler: str | None, workers: int | None):
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="20s"), None
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=40,
    )
    return Client(cluster), cluster


def run_sweep(
    cases: Iterable[tuple[str | None, Spec]],
    cache_dir: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
) -> dict:
    """Run every case (cached ones are read back), fit, and return the results document."""
    t0 = time.perf_counter()
    cache = ResultCache(cache_dir)
    cases = [(study or classify(spec), spec) for study, spec in cases]
    keys = [spec.content_hash(__version__) for _, spec in cases]
    results: dict[str, dict] = {}
    for key in keys:
        hit = cache.get(key)
        if hit is not None:
            results[key] = hit
    todo = {k: spec for k, (_, spec) in zip(keys, cases, strict=True) if k not in results}
    computed = 0
    if todo:
        from distributed import as_completed

        client, cluster = _client(scheduler, workers)
        try:
            futures = {
                client.submit(run_case, spec.model_dump_json(), key=f"flexswim-case-{k}", pure=False): k
                for k, spec in todo.items()
            }
            for fut in as_completed(futures):
                k = futures[fut]
                try:
                    res = fut.result()
                except Exception as exc:  # e.g. KilledWorker after repeated worker deaths
                    res = {"converged": False, "failure": f"worker failed: {type(exc).__name__}: {exc}"}
                results[k] = res
                if res.get("converged") or "failure" in res:
                    cache.put(k, res)
                computed += 1
                if progress:
                    progress(len(results), len(keys), f"St = {res.get('St')}")
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    out_cases = []
    for (study, spec), key in zip(cases, keys, strict=True):
        res = dict(results[key])
        res.setdefault("spec", spec.model_dump(mode="json"))
        res["study"] = study
        res["hash"] = key
        out_cases.append(res)
    return {
        "cases": out_cases,
        "fit": fit_cases(out_cases),
        "provenance": {
            "version": __version__,
            "computed": computed,
            "cached": len(keys) - computed,
            "wall_time": time.perf_counter() - t0,
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.platform()}",
            "scheduler": scheduler or f"embedded LocalCluster ({workers or os.cpu_count()} workers)",
        },
    }


# -- fitting ---------------------------------------------------------------------------------------
def _columns(cases: list[dict]) -> dict[str, np.ndarray]:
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
    """The scaling-law fits of MODEL.md section 6 on the converged cases; each fit says its n."""
    c = _columns(cases)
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
    groups = an.group_by([(round(float(a), 9),) for a in c["A_star"][vd]], c["A_star"][vd], c["St"][vd])
    a_vd = np.array([g[0].mean() for g in groups.values()])
    st_vd = np.array([g[1].mean() for g in groups.values()])
    p = attempt("p", lambda: an.fit_p(a_vd, st_vd))
    if p and p["n"] >= 1:
        fit["p"] = p
        k = attempt("k0/k1/k2", lambda: an.fit_pressure(c["A_star"][pd], c["St"][pd], c["cp"][pd], p))
        if k:
            fit.update(k)
            g = an.remainder_g(
                c["A_star"][pd], c["St"][pd], c["cp"][pd], 0 * c["cp"][pd], 1 + 0 * c["cp"][pd], k
            )
            fit["g_over_st2"] = [
                {"A_star": float(a), "cp": float(cp), "value": float(v)}
                for a, cp, v in zip(c["A_star"][pd], c["cp"][pd], g / c["St"][pd] ** 2, strict=True)
            ]
            pred = an.st_pressure_prediction(
                c["A_star"][pd], c["cp"][pd], p["value"], k["k0"]["value"], k["k2"]["value"]
            )
            small = c["A_star"][pd] < an.SMALL_AMPLITUDE
            if small.any():
                rel = np.abs(pred[small] / c["St"][pd][small] - 1)
                fit["pressure_prediction_error"] = {
                    "max": float(rel.max()),
                    "mean": float(rel.mean()),
                    "n": int(small.sum()),
                }
            if sf.any():
                k3 = attempt(
                    "k3", lambda: an.fit_k3(c["A_star"][sf], c["St"][sf], c["alpha"][sf], c["Re"][sf], k)
                )
                if k3:
                    fit["k3"] = k3
                    k1, k2 = k["k1"]["value"], k["k2"]["value"]
                    ac = an.alpha_crossover(k1, k2, k3["value"])
                    hi = an.alpha_crossover(k1, k2, k3["value"] + k3["stderr"])
                    lo = an.alpha_crossover(k1, k2, max(k3["value"] - k3["stderr"], 1e-12))
                    fit["alpha_crossover"] = {
                        "value": ac,
                        "stderr": 0.5 * abs(lo - hi),
                        "n": k3["n"],
                        "at": {"A_star": 0.2, "Re": 3000.0},
                    }
                    pred = an.st_friction_prediction(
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
        groups = an.group_by(keys, c["Sw"][sf], c["Re"][sf])
        exps = []
        for (alpha, a_star), (sw, re) in groups.items():
            e = attempt(
                f"re_sw_exponent alpha={alpha} A*={a_star}", lambda sw=sw, re=re: an.fit_power_law(sw, re)
            )
            if e:
                exps.append({"alpha": alpha, "A_star": a_star, **e})
        fit["re_sw_exponent"] = exps
    return fit


# -- output ----------------------------------------------------------------------------------------
# One row per case: the scalar result fields, then the spec fields the presets vary.
SPEC_COLUMNS = {
    "cp": ("drag", "cp"),
    "alpha": ("drag", "alpha"),
    "length": ("body", "length"),
    "mass": ("body", "mass"),
    "frequency": ("gait", "frequency"),
    "viscosity": ("fluid", "viscosity"),
}
CSV_FIELDS = (
    "study",
    "hash",
    *(f for f in RESULT_FIELDS if f not in ("spec", "version")),
    *SPEC_COLUMNS,
    "wall_time",
    "failure",
)


def write_outputs(doc: dict, out_dir: str | Path, figures: bool = True) -> list[Path]:
    """results.json, cases.csv and the figures (PNG) into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "results.json", out / "cases.csv"]
    paths[0].write_text(json.dumps(doc, indent=1, allow_nan=False))
    with paths[1].open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        for c in doc["cases"]:
            s = c.get("spec", {})
            row = {k: c.get(k) for k in CSV_FIELDS}
            row.update({col: s.get(sec, {}).get(name) for col, (sec, name) in SPEC_COLUMNS.items()})
            w.writerow(row)
    if figures:
        from .figures import sweep_figures

        paths += sweep_figures(doc["cases"], doc["fit"], out)
    return paths


def fit_table(fit: dict) -> str:
    """A plain-text table of the fitted coefficients."""
    rows = ["quantity            value        stderr      n   range"]
    for name in ("p", "k0", "k1", "k2", "k3", "alpha_crossover"):
        if name in fit:
            f = fit[name]
            rng = "; ".join(f"{k} {v[0]:.3g}..{v[1]:.3g}" for k, v in f.get("range", {}).items())
            rows.append(f"{name:18s} {f['value']:12.5g} {f['stderr']:12.3g} {f['n']:4d}   {rng}")
    for e in fit.get("re_sw_exponent", []):
        label = f"Re~Sw^b a={e['alpha']:g} A*={e['A_star']:g}"
        rows.append(f"{label:18s} {e['value']:12.5g} {e['stderr']:12.3g} {e['n']:4d}")
    for note in fit.get("notes", []):
        rows.append(f"note: {note}")
    return "\n".join(rows)
