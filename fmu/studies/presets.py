"""The paper's three studies as presets, user sweep files, and the one classification of a case into a
study.

Presets: ``vortex-drag`` (no parasitic drag, A* in [0.01, 0.3], Sw in [1e2, 1e8] through the
viscosity), ``pressure-drag`` (C_P in [0.001, 0.1], alpha = 0, M = 100 kg/m, L = 1 m, f = 1 Hz,
wake cutoff 5 L: see PRESSURE_DRAG_WAKE_CUTOFF),
``skin-friction`` (C_P = 0, alpha in {1, 2, 4, 8, 16}, A* in {0.025, 0.2}, Sw in [1e1, 1e4] through the
frequency, M = 0.08 kg/m, L = 0.08 m, tolerance 5e-3, wake cutoff 2.5 L: see
SKIN_FRICTION_WAKE_CUTOFF) and ``paper`` (all three). ``quick`` shrinks each
grid and loosens the numerics (for tests and a first look).
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from flexswim.fmu.model.schema import Spec

STUDIES = ("vortex-drag", "pressure-drag", "skin-friction")
PRESETS = (*STUDIES, "paper")
# A user case with both C_P > 0 and alpha > 0 belongs to none of the paper's studies.
MIXED = "mixed"

# The laminar runs at small amplitude and low Re keep fluctuating by ~0.1-1 % from period to period
# (their speed is a small difference of wake-driven forces): St is asked to 0.5 % there.
SKIN_FRICTION_TOLERANCE = 5e-3
# The laminar swimmers at small amplitude are slow (U / (f L) = A*/St ~ 0.04): their first wake
# vortices take cutoff x St/A* periods to reach the cutoff, and steady state is judged only after
# that (300 periods, with 10^4 free vortices, at 10 L). Measured (10 panels, T/20, A* = 0.025,
# alpha = 1, Sw = 1e2): St = 0.5991, 0.5989, 0.5996, 0.6019 at cutoffs 1.25, 2.5, 5, 10 L, all within
# the study's 0.5 % tolerance of each other (3 s against 46 s); A* = 0.2, alpha = 1, Sw = 1e4: 0.25048
# against 0.25049 at 2.5 and 10 L. So the skin-friction study freezes its wake at 2.5 L.
SKIN_FRICTION_WAKE_CUTOFF = 2.5
# The pressure-drag study's slowest swimmers (A* = 0.02-0.04, C_P >= 0.01: U ~ 0.06 f L) spend most of
# their time letting the wake reach the cutoff: 10 L takes ~170 periods, with a free vortex shed per step
# (6000 at the freeze) and a direct wake sum growing as their square. St of its four slowest cases at
# cutoffs 2.5 / 5 / 10 L (2026-12-24, one core; docs/BENCHMARKS.md, "Slow swimmers"), default model:
# A* = 0.02, C_P = 0.1: 0.43218 / 0.42452 / 0.42498; C_P = 0.03: 0.21616 / 0.21618 / 0.21619; C_P = 0.01:
# 0.12262 / 0.12263 / 0.12263; A* = 0.04, C_P = 0.1: 0.37671 / 0.37666 / 0.37653. Paper scheme: 0.34242 /
# 0.34252 / 0.34226; 0.18843 / 0.18837 / 0.18837; 0.10975 / 0.10975 / 0.10974; 0.33218 / 0.33242 / 0.33242.
# At 5 L every one is within 0.11 % of 10 L (the study's tolerance is 0.1 %), 2.5 L is off by 1.7 % once;
# the eight runs take 83 s at 5 L against 227 s at 10 L. So the pressure-drag study freezes at 5 L.
PRESSURE_DRAG_WAKE_CUTOFF = 5.0
# Quick runs: coarse numerics, loose tolerance. Same physics, so the numbers are indicative only.
_QUICK_NUMERICS = {"panels": 10, "steps_per_period": 20, "max_periods": 60, "tolerance": 1e-2}


def _spec(study: str, amplitude_star: float, quick: bool, **fields: Any) -> tuple[str, Spec]:
    L = fields.pop("length", 1.0)
    numerics = dict(_QUICK_NUMERICS if quick else {})
    if "tolerance" in fields:
        tol = fields.pop("tolerance")
        numerics["tolerance"] = max(tol, numerics.get("tolerance", 0.0))
    if "wake_cutoff" in fields:
        numerics["wake_cutoff"] = fields.pop("wake_cutoff")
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
        # Without parasitic drag nothing viscous is left: St cannot depend on Sw (the tests show it
        # to round-off), so repeating an amplitude at several Sw would recompute one number. One case
        # per amplitude instead, their Sw spread over the paper's [1e2, 1e8] (through the viscosity),
        # so that the St-Sw figure still spans that range.
        a_stars = (
            [0.02, 0.05, 0.08, 0.2] if quick else [0.01, 0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.25, 0.3]
        )
        sws = np.geomspace(1e2, 1e8, len(a_stars))
        for a, sw in zip(a_stars, sws, strict=True):
            nu = 2 * math.pi * 1.0 * a * 1.0 * 1.0 / sw  # Sw = omega A L / nu, L = 1 m, f = 1 Hz
            cases.append(_spec(name, a, quick, viscosity=float(nu)))
    elif name == "pressure-drag":
        cps = [0.003, 0.03] if quick else [0.001, 0.003, 0.01, 0.03, 0.1]
        a_stars = [0.05, 0.08, 0.2] if quick else [0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.25, 0.3]
        for cp, a in itertools.product(cps, a_stars):
            cases.append(_spec(name, a, quick, cp=cp, wake_cutoff=PRESSURE_DRAG_WAKE_CUTOFF))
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
                    wake_cutoff=SKIN_FRICTION_WAKE_CUTOFF,
                )
            )
    return cases


def merge_spec(cases: list[tuple[str | None, Spec]], partial: dict) -> list[tuple[str | None, Spec]]:
    """Every case with a partial spec merged in (``partial``'s sections and fields replace the case's,
    e.g. {"numerics": {"shedding": "point"}}), validated again; pydantic ValidationError naming the
    field otherwise. A section's ``type`` (gait, motion) may be changed only with the fields it needs."""
    if not isinstance(partial, dict):
        raise ValueError(f"a partial spec is a JSON object, got {type(partial).__name__}")

    def merged(base: dict, extra: dict) -> dict:
        out = copy.deepcopy(base)
        for key, value in extra.items():
            if (
                isinstance(value, dict)
                and isinstance(out.get(key), dict)
                and value.get("type", out[key].get("type")) == out[key].get("type")
            ):
                out[key] = merged(out[key], value)
            else:
                out[key] = copy.deepcopy(value)
        return out

    return [
        (study, Spec.model_validate(merged(spec.model_dump(mode="json"), partial))) for study, spec in cases
    ]


def _set_path(data: dict, path: str, value: Any) -> None:
    keys = path.split(".")
    for k in keys[:-1]:
        nxt = data.setdefault(k, {})
        if not isinstance(nxt, dict):
            raise ValueError(
                f"grid key {path!r}: the base's {k!r} is a {type(nxt).__name__}, not an object of fields"
            )
        data = nxt
    data[keys[-1]] = value


# The top-level keys a sweep file may have, by form (a list of specs has none).
SWEEP_FILE_KEYS = ({"cases"}, {"base", "grid"})


def grid_specs(doc: dict) -> tuple[list[dict], list[str]]:
    """The specs of a grid sweep (every combination, the first key varying slowest) and a label of
    each ('gait.amplitude=0.1, drag.cp=0.01')."""
    grid, base = doc["grid"], doc.get("base", {})
    if not isinstance(grid, dict):
        raise ValueError("grid: expected an object of 'section.field': [values, ...]")
    if not grid:
        raise ValueError(
            "grid: the object is empty (the grid would have no cases); give at least one "
            "'section.field': [values, ...]"
        )
    if not isinstance(base, dict):
        raise ValueError(f"base: expected a spec (a JSON object), got {type(base).__name__}")
    for key, values in grid.items():
        if not isinstance(values, list):
            raise ValueError(
                f"grid {key!r}: expected a list of values, got the {type(values).__name__} {values!r} "
                f"(write [{json.dumps(values)}] for a single value)"
            )
        if not values:
            raise ValueError(f"grid {key!r}: the list of values is empty (the grid would have no cases)")
        if not key or any(not part for part in key.split(".")):
            raise ValueError(f"grid key {key!r}: expected 'section.field', e.g. 'gait.amplitude'")
    specs, labels = [], []
    for combo in itertools.product(*grid.values()):
        data = copy.deepcopy(base)
        for key, value in zip(grid, combo, strict=True):
            _set_path(data, key, value)
        specs.append(data)
        labels.append(", ".join(f"{k}={json.dumps(v)}" for k, v in zip(grid, combo, strict=True)))
    return specs, labels


def load_sweep_file(path: str | Path) -> list[tuple[str | None, Spec]]:
    """A user sweep from JSON: a list of specs, {"cases": [spec, ...]}, or a grid
    {"base": spec, "grid": {"gait.amplitude": [...], "drag.cp": [...]}} (all combinations, the first
    key varying slowest). Any other top-level key is refused, by name.

    Errors are ValueErrors on one line: a file that is not one of those forms names what is wrong
    (a grid value that is not a list names its key); a case that is not a valid spec names the
    case by its index (from 0, in file or grid order; a grid case also by its values) and the
    field, as flexswim.fmu.model.schema.format_validation_error words it (the pydantic
    ValidationError is chained as the cause). OSError and json.JSONDecodeError (itself a
    ValueError) come from reading the file."""
    from flexswim.fmu.model.schema import format_validation_error
    from pydantic import ValidationError

    doc = json.loads(Path(path).read_text())
    labels: list[str] | None = None
    if isinstance(doc, dict):
        form = next((keys for keys in SWEEP_FILE_KEYS if keys & doc.keys()), None)
        if form is None:
            raise ValueError(
                "a sweep file holds a list of specs, {'cases': [...]} or {'base': ..., 'grid': ...}"
                + (f"; got the keys {sorted(doc)}" if doc else "")
            )
        unknown = sorted(set(doc) - form)
        if unknown:
            raise ValueError(
                f"unknown top-level key {unknown[0]!r} in a sweep file of the form "
                f"{{{', '.join(repr(k) for k in sorted(form))}}}"
            )
        if form == {"cases"}:
            specs = doc["cases"]
            if not isinstance(specs, list):
                raise ValueError(f"cases: expected a list of specs, got {type(specs).__name__}")
        else:
            if "grid" not in doc:
                raise ValueError("base without grid: a grid sweep needs 'grid': {'section.field': [...]}")
            specs, labels = grid_specs(doc)
    elif isinstance(doc, list):
        specs = doc
    else:
        raise ValueError("a sweep file holds a list of specs, {'cases': [...]} or {'base': ..., 'grid': ...}")
    if not specs:  # the service's rule too (a sweep job has at least one case)
        raise ValueError("the sweep file has no cases: a sweep needs at least one")
    cases = []
    for i, data in enumerate(specs):
        name = f"case {i}" + (f" ({labels[i]})" if labels else "")
        if not isinstance(data, dict):
            raise ValueError(f"{name}: expected a spec (a JSON object), got {type(data).__name__}")
        try:
            cases.append((None, Spec.model_validate(data)))
        except ValidationError as exc:
            raise ValueError(f"{name}: {format_validation_error(exc)}") from exc
    return cases


def study_of_drag(cp: float, alpha: float) -> str | None:
    """The study of a case with these drag coefficients: no drag -> vortex-drag, C_P > 0 alone ->
    pressure-drag, alpha > 0 alone -> skin-friction, both -> mixed (in none of the paper's studies, so
    in no fit); None when either is not a number."""
    if not (math.isfinite(cp) and math.isfinite(alpha)):
        return None
    if cp > 0 and alpha > 0:
        return MIXED
    if alpha > 0:
        return "skin-friction"
    return "pressure-drag" if cp > 0 else "vortex-drag"


def classify(spec: Spec) -> str:
    """The study a validated spec belongs to (see :func:`study_of_drag`)."""
    return study_of_drag(spec.drag.cp, spec.drag.alpha)


def study_of(case: dict) -> str | None:
    """The study of a case result: its own label when it has a valid one, else from its spec's drag."""
    label = case.get("study")
    if label in (*STUDIES, MIXED):
        return label
    drag = (case.get("spec") or {}).get("drag") or {}

    def num(x: Any) -> float:
        try:
            return float(x)
        except (TypeError, ValueError):
            return math.nan

    return study_of_drag(num(drag.get("cp", 0.0)), num(drag.get("alpha", 0.0)))
