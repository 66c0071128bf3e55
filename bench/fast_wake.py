"""Does a fast multipole method pay for the wake? The direct Biot-Savart sum against a 2D Laplace FMM.

    python bench/fast_wake.py --update docs/BENCHMARKS.md      (part of `make bench`)

The wake's velocity (every free vortex feels every active one, with the Krasny core of
numerics.vortex_core) is a direct O(N^2) sum (fmu/model/vortex.py, add_induced_velocity). This
measures, on one core, for N = 10^3 ... 10^5 wake vortices:

- the direct sum as the model runs it (Krasny kernel, delta = 0.02 L), median wall time;
- the FMM of pyfmmlib (lfmm2dparttarg, the Laplace field at the sources, self excluded: the exact
  point-vortex kernel, the only one it has) at its precisions iprec = 1 and 2, median wall time, and
  its relative L2 error against the direct sum with the exact kernel;
- how far the exact kernel is from the Krasny kernel the model integrates (relative L2 difference of
  the two direct sums): the error an exact-kernel FMM would add before its own.

The vortices: the free wake of the slowest paper case (A* = 0.02, C_P = 0.1, the paper's scheme)
after 100 periods (4000 vortices), subsampled below that and, above it, each vortex split into
copies scattered by 0.003 L (circulation shared), so that the points keep the wake's layout.
pyfmmlib is the `bench` extra (`make bench` installs it); without it only the direct sums are
measured.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, before any library starts its threads

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from flexswim.fmu.model.simulation import Simulation  # noqa: E402
from flexswim.fmu.model.vortex import add_induced_velocity  # noqa: E402
from flexswim.fmu.studies.presets import merge_spec, preset_cases  # noqa: E402
from mdsection import cpu_model, git_commit, section_main  # noqa: E402

HEADING = "## A fast wake: direct sum against a 2D FMM (bench/fast_wake.py)"
SIZES = (1000, 2000, 4000, 10000, 20000, 100000)
CORE = 0.02  # numerics.vortex_core's default, body lengths (L = 1 m here)
PERIODS = 100


def _wake() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The free wake of the slowest paper case (paper scheme) after PERIODS periods."""
    scheme = json.loads((Path(__file__).resolve().parents[1] / "docs" / "paper-scheme.json").read_text())
    cases = merge_spec(preset_cases("pressure-drag"), scheme)
    spec = next(s for _, s in cases if abs(s.gait.amplitude - 0.02) < 1e-12 and abs(s.drag.cp - 0.1) < 1e-12)
    sim = Simulation(spec, initial_speed=0.058)
    for _ in range(PERIODS * spec.numerics.steps_per_period):
        sim.step()
    w = sim.flow.wake
    a = w.active
    return w.x[a].copy(), w.y[a].copy(), w.gamma[a].copy()


def _points(wake, n: int, seed: int = 0):
    x, y, g = wake
    rng = np.random.default_rng(seed)
    if n <= x.size:
        i = np.sort(rng.choice(x.size, n, replace=False))
        return x[i], y[i], g[i] * x.size / n
    k = rng.integers(0, x.size, n)
    return (x[k] + 0.003 * rng.standard_normal(n), y[k] + 0.003 * rng.standard_normal(n), g[k] * x.size / n)


def _median(fn, *args) -> float:
    """Median wall time of fn(*args) after a first call (3 runs from 20000 vortices, else 7)."""
    fn(*args)
    reps = 3 if args[0].size >= 20000 else 7
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _direct(x, y, g, delta2: float) -> np.ndarray:
    u, v = np.zeros(x.size), np.zeros(x.size)
    add_induced_velocity(x, y, x, y, g, delta2, u, v)  # the self term is 0 (dx = dy = 0)
    return np.array([u, v])


def _fmm(x, y, g, iprec: int) -> np.ndarray:
    import pyfmmlib

    src = np.array([x, y])
    one = np.zeros((2, 1))
    out = pyfmmlib.lfmm2dparttarg(
        iprec=iprec, source=src, ifcharge=1, charge=g.astype(complex), ifdipole=0,
        dipstr=np.zeros(x.size, complex), dipvec=src, ifpot=0, iffld=1, ifhess=0, ntarget=1, target=one,
        ifpottarg=0, pottarg=np.zeros(1, complex), iffldtarg=0, fldtarg=np.zeros((2, 1), complex),
        ifhesstarg=0, hesstarg=np.zeros((3, 1), complex),
    )  # fmt: skip
    fld = out[2].real  # grad of sum g log|z - z_j|: the velocity is its normal, over 2 pi
    return np.array([-fld[1], fld[0]]) / (2 * np.pi)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(((a - b) ** 2).sum() / (b**2).sum()))


def make() -> list[str]:
    try:
        import pyfmmlib  # noqa: F401

        have_fmm = True
    except ImportError:
        have_fmm = False
    wake = _wake()
    rows = []
    for n in SIZES:
        x, y, g = _points(wake, n)
        t_dir = _median(_direct, x, y, g, CORE**2)
        exact = _direct(x, y, g, 1e-300)
        krasny = _direct(x, y, g, CORE**2)
        row = [f"{n}", f"{t_dir * 1e3:.2f} ms", f"{n * n / t_dir:.3g}", f"{_rel(exact, krasny):.2e}"]
        for iprec in (1, 2):
            if not have_fmm:
                row += ["-", "-", "-"]
                continue
            t = _median(_fmm, x, y, g, iprec)
            err = _rel(_fmm(x, y, g, iprec), exact)
            row += [f"{t * 1e3:.2f} ms", f"{err:.1e}", f"{t_dir / t:.2f}"]
        rows.append(row)
        print(" | ".join(row), flush=True)
    vortices = wake[0].size
    lines = [
        HEADING,
        "",
        f"`python bench/fast_wake.py --update docs/BENCHMARKS.md`, {dt.date.today()}, commit {git_commit()}, "
        f"{cpu_model()}, one core (OMP_NUM_THREADS=1). The wake of the slowest paper case (A* = 0.02, "
        f"C_P = 0.1, paper scheme) after {PERIODS} periods ({vortices} free vortices), subsampled or split "
        "(module docstring). Direct: the model's sum (Krasny core 0.02 L), median; FMM: pyfmmlib's "
        "lfmm2dparttarg "
        "(exact point-vortex kernel), median, its relative L2 error against the exact-kernel direct sum, and "
        "the direct sum's time over the FMM's.",
        "",
        "| vortices | direct | pairs/s | exact kernel against Krasny (rel. L2) | FMM iprec 1 | its error | "
        "speed-up | FMM iprec 2 | its error | speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *("| " + " | ".join(r) + " |" for r in rows),
    ]
    if not have_fmm:
        lines += ["", "pyfmmlib is not installed here (the `bench` extra): the FMM columns are empty."]
    return lines


if __name__ == "__main__":
    raise SystemExit(section_main(__doc__, HEADING, make))
