"""What reproducible numbers cost in speed: the kernels' fast-math flags (fmu/model/jit.py).

    python bench/fastmath_cost.py --update docs/BENCHMARKS.md      (part of `make bench`)

The kernels are compiled with the value-preserving flags only (jit.STRICT_FLAGS: no reassociation),
so that the same inputs give the same bits in every process. This measures what that costs against
numba's full fast-math (reassociation allowed, as before the change) and against no fast-math at
all, on the same source:

- the Biot-Savart sum (vortex.add_induced_velocity's loop, the hot kernel), n x n desingularised
  pairs, the one Python function compiled three ways in this process, medians of 7 after warm-up;
- one default case to steady state (A* = 0.2, C_P = 0.01), each in a fresh process, strict flags
  (the default) against FLEXSWIM_FASTMATH=0 (no flag: the reference of docs/MODEL.md's
  machine-to-machine spread), medians of 3, the two alternated.
"""

from __future__ import annotations

import datetime as dt
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent))

from flexswim.fmu.model import jit, vortex  # noqa: E402
from mdsection import cpu_model, git_commit, section_main  # noqa: E402

HEADING = "## Fast-math flags and reproducible numbers (bench/fastmath_cost.py)"
CASE = (
    "import time; from flexswim.fmu.model.schema import Spec; from flexswim.fmu.model.steady import run; "
    "s = Spec.model_validate({'drag': {'cp': 0.01}}); run(s.model_copy(update={'numerics': "
    "s.numerics.model_copy(update={'max_periods': 2})})); t = time.perf_counter(); r = run(s); "
    "print(time.perf_counter() - t, r.St)"
)


def _compiled(flags):
    """The Biot-Savart loop compiled with ``flags`` (its inner helper with the same flags)."""
    inner = njit(fastmath=flags, error_model="numpy", nogil=True)(vortex._add_velocity.py_func)

    def outer(tx, ty, sx, sy, sg, delta2, out_u, out_v):
        inner(tx, ty, sx, sy, sg, (delta2, 0.0), out_u, out_v)

    return njit(fastmath=flags, error_model="numpy", nogil=True)(outer)


def _pairs_per_second(fn, n: int) -> float:
    rng = np.random.default_rng(1)
    tx, ty, sx, sy, sg = (rng.standard_normal(n) for _ in range(5))
    u, v = np.zeros(n), np.zeros(n)
    fn(tx, ty, sx, sy, sg, 4e-4, u, v)
    reps = max(1, int(2e8 // (n * n)))
    times = []
    for _ in range(7):
        t = time.perf_counter()
        for _ in range(reps):
            fn(tx, ty, sx, sy, sg, 4e-4, u, v)
        times.append((time.perf_counter() - t) / reps)
    return n * n / statistics.median(times)


def _case_seconds(fastmath: bool) -> tuple[float, float]:
    env = {**os.environ, "FLEXSWIM_FASTMATH": "1" if fastmath else "0"}
    out = subprocess.run([sys.executable, "-c", CASE], env=env, capture_output=True, text=True, check=True)
    wall, st = out.stdout.split()
    return float(wall), float(st)


def make() -> list[str]:
    variants = {
        "strict flags (the default: nnan, ninf, nsz, contract)": set(jit.STRICT_FLAGS),
        "full fast-math (reassociation allowed, as before the change; the same source)": True,
        "no fast-math (FLEXSWIM_FASTMATH=0)": False,
    }
    fns = {label: _compiled(flags) for label, flags in variants.items()}
    commit, cpu = git_commit(), cpu_model()
    lines = [
        HEADING,
        "",
        f"`python bench/fastmath_cost.py --update docs/BENCHMARKS.md`, {dt.date.today().isoformat()}, commit "
        f"{commit}, {cpu}. Biot-Savart sum: pairs per second, median of 7, the same source "
        "compiled three ways in one process.",
        "",
        "| flags | 500 x 500 | 2000 x 2000 | 8000 x 8000 | against strict (2000 x 2000) |",
        "|---|---|---|---|---|",
    ]
    rates = {label: [_pairs_per_second(fn, n) for n in (500, 2000, 8000)] for label, fn in fns.items()}
    ref = rates[next(iter(rates))][1]
    for label, r in rates.items():
        cells = " | ".join(f"{x:.3g}" for x in r)
        lines.append(f"| {label} | {cells} | {r[1] / ref:.2f} |")
        print(lines[-1], flush=True)
    times: dict[bool, list[float]] = {True: [], False: []}
    sts: dict[bool, float] = {}
    for _ in range(3):
        for fm in (True, False):
            wall, st = _case_seconds(fm)
            times[fm].append(wall)
            sts[fm] = st
    strict, none = statistics.median(times[True]), statistics.median(times[False])
    lines += [
        "",
        "One default case to steady state (A* = 0.2, C_P = 0.01), in a fresh process each, numba warm "
        "(run once for 2 periods first), medians of 3, alternated:",
        "",
        "| flags | wall time | runs | St |",
        "|---|---|---|---|",
        f"| strict (the default) | {strict:.2f} s | {', '.join(f'{x:.2f}' for x in times[True])} | "
        f"{sts[True]:.6f} |",
        f"| none (FLEXSWIM_FASTMATH=0) | {none:.2f} s | {', '.join(f'{x:.2f}' for x in times[False])} | "
        f"{sts[False]:.6f} |",
        "",
        f"On the whole case the strict flags take {strict / none:.2f} times the no-flag time; full "
        "fast-math can gain at most the Biot-Savart ratio above on that kernel's share of a step.",
        "",
    ]
    return lines


if __name__ == "__main__":
    sys.exit(section_main(__doc__, HEADING, make))
