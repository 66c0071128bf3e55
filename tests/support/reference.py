"""The reference set: short runs of every path through the model core, recorded once and compared after
each change of the core's code that must not change its numbers.

Each case is computed by :func:`compute` into a flat dict of named numbers (result fields, and samples
of every recorded time series); ``reference_cases.json`` holds what the code gave when the set was
recorded (its ``recorded_at`` says which commit). tests/fmu/model/test_reference.py recomputes every
case and compares each number within REL_TOL of its own series' scale.

Record it again only for a change that is meant to move the numbers (and say so in the commit):

    .venv/bin/python tests/support/reference.py --record
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
from pathlib import Path

import numpy as np

REFERENCE_FILE = Path(__file__).with_name("reference_cases.json")
REL_TOL = 1e-12
# On another CPU type the bits differ (OpenBLAS's and numpy's kernels dispatch on the CPU), and the
# free swimmer's Newton coupling, converged to 1e-10 of the speed, turns a last-bit difference into a
# force difference of up to 2e-9 of its scale (the coupling's error divided by dt, times the mass):
# measured between the kernels compiled with and without reassociation, whose code differs more than
# two CPUs' builds do. This bound is 50x that.
OTHER_MACHINE_TOL = 1e-7


def machine() -> str:
    """The CPU model and whether it has AVX-512: the machine type a reference was recorded on."""
    text = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    model = next(
        (ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("model name")), "?"
    )
    return f"{model} | {'avx512f' if ' avx512f' in text else 'no avx512f'}"


SMALL = {"panels": 10, "steps_per_period": 20}
PLATE = {"type": "heave_pitch", "heave": 0.02, "pitch": 5.0, "phase": 90.0, "pivot": 0.3, "frequency": 0.6}

# name -> (how it is run, the spec document, what else the run needs)
CASES: dict[str, tuple[str, dict, dict]] = {
    "free_default_steady": ("steady", {}, {"max_periods": 4}),
    "free_cp_steady": ("steady", {"drag": {"cp": 0.05}, "numerics": SMALL}, {"max_periods": 6}),
    "free_laminar_alpha": (
        "steady",
        {
            "gait": {"amplitude": 0.016, "frequency": 4.0},
            "body": {"length": 0.08, "mass": 0.08},
            "drag": {"alpha": 4.0},
            "numerics": SMALL,
        },
        {"max_periods": 4},
    ),
    "free_cold_start": (
        "steady",
        {"drag": {"cp": 0.01}, "numerics": SMALL},
        {"max_periods": 4, "cold": True},
    ),
    "free_suction": (
        "steady",
        {"drag": {"cp": 0.02}, "numerics": {**SMALL, "leading_edge_suction": True}},
        {"max_periods": 4},
    ),
    "free_point_shedding": (
        "steady",
        {"drag": {"cp": 0.02}, "numerics": {**SMALL, "shedding": "point"}},
        {"max_periods": 4},
    ),
    "free_midpoint_com": ("steady", {"body": {"com": "midpoint"}, "numerics": SMALL}, {"max_periods": 4}),
    "towed_wave": (
        "steady",
        {"gait": {"amplitude": 0.05}, "motion": {"type": "towed", "speed": 0.8}, "numerics": SMALL},
        {"max_periods": 4},
    ),
    "towed_plate": (
        "steady",
        {"gait": PLATE, "motion": {"type": "towed", "speed": 1.0}, "numerics": SMALL},
        {"max_periods": 4},
    ),
    "towed_plate_suction_point": (
        "steady",
        {
            "gait": PLATE,
            "motion": {"type": "towed", "speed": 1.0},
            "numerics": {**SMALL, "leading_edge_suction": True, "shedding": "point"},
        },
        {"max_periods": 4},
    ),
    "free_plate": ("steady", {"gait": PLATE, "numerics": SMALL}, {"max_periods": 3}),
    "linear_free": ("steady", {"drag": {"cp": 0.01}, "numerics": {"method": "linear"}}, {}),
    "linear_towed_wave": (
        "steady",
        {"gait": {"amplitude": 0.01}, "motion": {"type": "towed"}, "numerics": {"method": "linear"}},
        {},
    ),
    "linear_towed_plate_suction": (
        "steady",
        {
            "gait": PLATE,
            "motion": {"type": "towed"},
            "numerics": {"method": "linear", "leading_edge_suction": True},
        },
        {},
    ),
    "inputs_changed_mid_run": ("inputs", {"drag": {"cp": 0.01}, "numerics": SMALL}, {}),
    "fmu_step_loop": ("fmu", {}, {}),
}


def _spec(doc: dict, max_periods: int | None = None):
    """The case's spec, on the node lattice (the lattice the set was recorded with: it stays selectable
    by name, and its numbers are what this set keeps; the quarter lattice has its own tests)."""
    from flexswim.fmu.model.schema import Spec

    doc = json.loads(json.dumps(doc))
    if max_periods is not None:
        doc.setdefault("numerics", {})["max_periods"] = max_periods
    if doc.get("numerics", {}).get("method") != "linear":
        doc.setdefault("numerics", {}).setdefault("lattice", "node")
    return Spec.model_validate(doc)


def _flatten(prefix: str, value, out: dict) -> None:
    if isinstance(value, bool) or value is None:
        out[prefix] = value
    elif isinstance(value, (int, float)):
        out[prefix] = float(value)


def _samples(name: str, series: np.ndarray, out: dict) -> None:
    """Every 7th value and the last of a time series, with the series' scale (max |value|)."""
    series = np.asarray(series, dtype=float)
    picks = list(range(0, series.shape[0], 7)) + [series.shape[0] - 1]
    out[f"{name}.scale"] = float(np.abs(series).max()) if series.size else 0.0
    for i in picks:
        out[f"{name}[{i}]"] = float(series[i])


def _steady(doc: dict, extra: dict) -> dict:
    from flexswim.fmu.model.steady import run

    spec = _spec(doc, extra.get("max_periods"))
    result = run(spec, accelerate=not extra.get("cold", False), keep_simulation=True)
    sim = result.simulation
    out: dict = {}
    for key, value in result.document().items():
        if key not in ("wall_time", "spec", "version"):
            _flatten(key, value, out)
    if sim is not None:
        for name, series in sim.records().items():
            _samples(name, series, out)
    return out


def _inputs(doc: dict, extra: dict) -> dict:
    """A Simulation stepped by hand, its amplitude, frequency and drag changed between steps."""
    from flexswim.fmu.model.simulation import Simulation

    sim = Simulation(_spec(doc), initial_speed=0.7)
    n = sim.spec.numerics.steps_per_period
    for _ in range(n):
        sim.step()
    sim.set_inputs(amplitude=0.25, cp=0.02)
    for _ in range(n):
        sim.step()
    sim.set_inputs(frequency=1.3, alpha=1.0)
    sim.advance(0.77)
    out: dict = {}
    for name, series in sim.records().items():
        _samples(name, series, out)
    return out


def _fmu(doc: dict, extra: dict) -> dict:
    """The FMI 2.0 FMU in fmpy's simulate_fmu, with a frequency and an amplitude step as inputs."""
    import tempfile

    from flexswim.fmu.fmi.build import build_fmu
    from fmpy import simulate_fmu

    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu(Path(tmp) / "Swimmer.fmu")
        signals = np.array(
            [(0.0, 1.0, 0.2, 0.0, 0.0), (1.5, 1.0, 0.2, 0.0, 0.0), (1.5, 1.4, 0.15, 0.01, 0.0)]
            + [(4.0, 1.4, 0.15, 0.01, 0.0)],
            dtype=[(name, np.float64) for name in ("time", "frequency", "amplitude", "cp", "alpha")],
        )
        r = simulate_fmu(
            str(path),
            stop_time=4.0,
            output_interval=0.1,
            start_values={**SMALL, "lattice": "node"},
            input=signals,
            output=["thrust", "lateral_force", "U", "V", "x", "y", "U_mean", "thrust_mean", "St", "residual"],
        )
    out: dict = {}
    for name in r.dtype.names:
        if name != "time":
            _samples(name, r[name], out)
    return out


RUNNERS = {"steady": _steady, "inputs": _inputs, "fmu": _fmu}


def compute(name: str) -> dict:
    kind, doc, extra = CASES[name]
    return RUNNERS[kind](doc, extra)


# Numbers whose own size is no measure of their precision, and the scale they are compared on: the
# period-mean thrust and drag of a free swimmer balance (a small difference of the thrust's swing), the
# residual is a relative number (precise to round-off of 1), Kelvin's total is round-off of the bound
# circulation.
SCALE_OF = {"thrust": "thrust.scale", "drag": "thrust.scale", "total_circulation": "bound_circulation.scale"}
UNIT_SCALE = ("residual",)


def _scale(key: str, a: float, b: float, expected: dict) -> float:
    series = key.split("[")[0].removesuffix(".scale")
    scale = max(abs(a), abs(b))
    if key in UNIT_SCALE:
        return max(scale, 1.0)
    if "[" in key or key.endswith(".scale") or series in SCALE_OF:
        ref = SCALE_OF.get(series, f"{series}.scale")
        scale = max(scale, expected.get(ref, 0.0), expected.get(f"{series}.scale", 0.0))
    return scale


def mismatches(expected: dict, got: dict, rel: float = REL_TOL) -> list[str]:
    """Numbers that differ by more than ``rel`` of their scale (:func:`_scale`: a series' max |value|,
    else the number itself, except the few of SCALE_OF and UNIT_SCALE)."""
    bad = []
    for key in sorted(set(expected) | set(got)):
        a, b = expected.get(key, "missing"), got.get(key, "missing")
        if isinstance(a, float) and isinstance(b, float):
            scale = _scale(key, a, b, expected)
            if not (abs(a - b) <= rel * scale or (math.isnan(a) and math.isnan(b))):
                bad.append(f"{key}: {a!r} != {b!r} (relative {abs(a - b) / scale:.2e})")
        elif a != b:
            bad.append(f"{key}: {a!r} != {b!r}")
    return bad


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--record", action="store_true", help="compute every case and write the reference file")
    ap.add_argument("--check", action="store_true", help="compute every case and compare with the file")
    args = ap.parse_args()
    if args.record:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent
        ).stdout.strip()
        doc = {"recorded_at": commit, "machine": machine(), "cases": {n: compute(n) for n in CASES}}
        REFERENCE_FILE.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
        print(f"wrote {REFERENCE_FILE} ({len(CASES)} cases, at {commit})")
    elif args.check:
        doc = json.loads(REFERENCE_FILE.read_text())
        rel = REL_TOL if doc["machine"] == machine() else OTHER_MACHINE_TOL
        for name in CASES:
            bad = mismatches(doc["cases"][name], compute(name), rel)
            print(f"{name}: {'ok' if not bad else f'{len(bad)} differ, e.g. ' + bad[0]}")


if __name__ == "__main__":
    main()
