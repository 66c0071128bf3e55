"""Richardson extrapolation in the number of elements: its order, its cost, and the large-amplitude
first-order error it removes.

    python bench/richardson_study.py --update docs/BENCHMARKS.md      (part of `make bench`)

- Free swimmer, A* = 0.2, C_P = 0, 0.01, 0.1, the default lattice and time step (T/40), tolerance
  1e-6: St at N = 10, 20, 40, 80, 160 elements and the extrapolation R(N) = 2 St(2N) - St(N), which
  ``numerics.extrapolation = "richardson"`` returns for panels = N (fmu/model/richardson.py), each
  with the order of its successive differences; the error of each against the finest R.
- The route's cost: the default case (A* = 0.2, C_P = 0.01, tolerance 1e-3) without and with the
  extrapolation, measured alternately in one process (numba warm), median of 5.
- Why the lattice is first order at large amplitude: a towed wave swimmer at U = 0.625 m/s (near
  the zero-thrust speed of A* = 0.2), A* = 0.05, 0.1, 0.2, T/40, 14 periods, N = 20 .. 160: each
  load X fitted as X_inf + a / N + b / N^2 on the three finest lattices; a / X_inf is the relative
  first-order coefficient (the relative error at N elements is about a / (N X_inf)).
- The same on a rigid flat plate heaving at k = 1, h0/c = 0.0025 (the linear limit), 0.05 and 0.2:
  no curvature, only the amplitude of the motion.
"""

from __future__ import annotations

import datetime as dt
import math
import statistics
import sys
import time

import numpy as np
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.simulation import Simulation
from flexswim.fmu.model.steady import first_harmonic, run
from lattice_study import LATTICES, NOISY, _order, free
from mdsection import cpu_model, git_commit, section_main
from support.physics import harmonic, plate_spec, run_periods  # tests/ on the path: lattice_study

HEADING = "## Richardson extrapolation in N (bench/richardson_study.py)"
FREE_N = (10, 20, 40, 80, 160)
TOWED_N = (20, 40, 80, 160)
TOLERANCE = 1e-6


def _free_section() -> list[str]:
    out = [
        f"Free swimmer, A* = 0.2, T/40, tolerance {TOLERANCE:g}: St of the lattice at N elements, and the "
        "extrapolated R(N) = 2 St(2N) - St(N) (what `--panels N --extrapolation richardson` returns); "
        "in parentheses the error against the finest R and the wall time of the run at N.",
        "",
        "| C_P | value | " + " | ".join(f"N = {n}" for n in FREE_N) + " | orders of differences |",
        "|---|---|" + "---|" * len(FREE_N) + "---|",
    ]
    for cp in (0.0, 0.01, 0.1):
        rows = [free(n, LATTICES["quarter"], 0.2, cp, spp=40, tolerance=TOLERANCE) for n in FREE_N]
        st = [s for s, _, _ in rows]
        r = [2 * b - a for a, b in zip(st[:-1], st[1:], strict=True)]
        ref = r[-1]
        plain = [f"{s:.6f}{m} ({100 * (s / ref - 1):+.4f} %, {w:.1f} s)" for s, w, m in rows]
        extra = [f"{x:.6f} ({100 * (x / ref - 1):+.4f} %)" for x in r[:-1]] + [f"{ref:.6f} (reference)", ""]
        out.append(f"| {cp:g} | St | " + " | ".join(plain) + f" | {_orders(st)} |")
        out.append(f"| {cp:g} | R | " + " | ".join(extra) + f" | {_orders(r)} |")
        print(*out[-2:], sep="\n", flush=True)
    out += [
        "",
        f"{NOISY.strip()}: stationary but noisy at the tolerance {TOLERANCE:g}: the mean of the last 20 "
        "periods.",
    ]
    return out


def _orders(values: list[float]) -> str:
    diffs = [a - b for a, b in zip(values[:-1], values[1:], strict=True)]
    return ", ".join(_order(diffs)[1:])


def _cost_section() -> list[str]:
    def spec(extrapolation: str) -> Spec:
        num = {"extrapolation": extrapolation}
        return Spec.model_validate({"gait": {"amplitude": 0.2}, "drag": {"cp": 0.01}, "numerics": num})

    plain, route = spec("none"), spec("richardson")
    run(route)  # numba warm at both lattices
    times: dict[str, list[float]] = {"none": [], "richardson": []}
    st: dict[str, float] = {}
    for _ in range(5):
        for s in (plain, route):
            t = time.perf_counter()
            r = run(s)
            times[s.numerics.extrapolation].append(time.perf_counter() - t)
            st[s.numerics.extrapolation] = float(r.St or math.nan)
    out = [
        "",
        "The route's cost: one default case to steady state (A* = 0.2, C_P = 0.01, tolerance 1e-3), in one "
        "process, the two measured alternately (5 each).",
        "",
        "| numerics | St | wall time, median of 5 | runs |",
        "|---|---|---|---|",
    ]
    for name, label in (
        ("none", "default (20 elements)"),
        ("richardson", "--extrapolation richardson (20 and 40)"),
    ):
        runs = ", ".join(f"{t:.2f}" for t in times[name])
        out.append(f"| {label} | {st[name]:.6f} | {statistics.median(times[name]):.2f} s | {runs} |")
    print(*out, sep="\n", flush=True)
    return out


def towed_loads(a_star: float, n: int, speed: float = 0.625, periods: int = 14) -> dict[str, float]:
    """Last-period loads of a towed wave swimmer at the default numerics (T/40) and ``n`` elements:
    lateral-force and moment first-harmonic amplitudes, mean power and mean thrust."""
    spp = 40
    num = {"panels": n, "steps_per_period": spp}
    doc = {"gait": {"amplitude": a_star}, "motion": {"type": "towed", "speed": speed}, "numerics": num}
    sim = Simulation(Spec.model_validate(doc))
    for _ in range(periods * spp):
        sim.step()
    rec = sim.records()
    seg = slice(1 + (periods - 1) * spp, 1 + periods * spp)
    omega = 2 * math.pi * sim.inputs.frequency
    return {
        "lateral force": abs(first_harmonic(rec["t"][seg], rec["lateral_force"][seg], omega)),
        "moment": abs(first_harmonic(rec["theta"][seg], rec["moment"][seg], 1.0)),
        "power": float(rec["power"][seg].mean()),
        "thrust": float(rec["thrust"][seg].mean()),
    }


def _towed_section() -> list[str]:
    out = [
        "",
        "Towed wave swimmer at 0.625 m/s, T/40, 14 periods: each load fitted as X_inf + a/N + b/N^2 on "
        "N = 40, 80, 160; a / X_inf (the relative error at N elements is about a / (N X_inf)) and the "
        "orders of successive differences over N = 20 .. 160.",
        "",
        "| A* | lateral force | moment | power | thrust |",
        "|---|---|---|---|---|",
    ]
    for a_star in (0.05, 0.1, 0.2):
        rows = [towed_loads(a_star, n) for n in TOWED_N]
        cells = []
        for key in ("lateral force", "moment", "power", "thrust"):
            x = [row[key] for row in rows]
            n = np.array(TOWED_N[1:], dtype=float)
            x_inf, a, _ = np.linalg.solve(np.c_[np.ones(3), 1 / n, 1 / n**2], np.array(x[1:]))
            cells.append(f"a/X_inf = {a / x_inf:+.4f}; orders {_orders(x)}")
        out.append(f"| {a_star:g} | " + " | ".join(cells) + " |")
        print(out[-1], flush=True)
    return out


def plate_lift(heave: float, n: int) -> float:
    """Lift amplitude (N/m) of a towed flat plate heaving at k = 1 (chord 1 m, U = 1 m/s), the
    default time step T/40, vortex core and wake cutoff, 8 periods."""
    spec = plate_spec(1.0, heave=heave, panels=n, spp=40, vortex_core=0.02, wake_cutoff=10.0)
    return abs(harmonic(run_periods(spec, 8), "lateral_force"))


def _plate_section() -> list[str]:
    out = [
        "",
        "Heaving flat plate (rigid, no curvature), k = 1, T/40, 8 periods, vortex core 0.02 c: the lift "
        "amplitude at N elements, and the orders of successive differences (and of the extrapolations "
        "2 L(2N) - L(N)).",
        "",
        "| h0 / c | N = 20 | N = 40 | N = 80 | N = 160 | N = 320 | orders | orders, extrapolated |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for heave, ns in ((0.0025, (20, 40, 80, 160)), (0.05, (20, 40, 80, 160)), (0.2, (20, 40, 80, 160, 320))):
        lift = [plate_lift(heave, n) for n in ns]
        r = [2 * b - a for a, b in zip(lift[:-1], lift[1:], strict=True)]
        cells = [f"{x:.7g}" for x in lift] + [""] * (5 - len(ns))
        out.append(f"| {heave:g} | " + " | ".join(cells) + f" | {_orders(lift)} | {_orders(r)} |")
        print(out[-1], flush=True)
    return out


def make() -> list[str]:
    t0 = time.perf_counter()
    lines = [
        HEADING,
        "",
        f"`python bench/richardson_study.py --update docs/BENCHMARKS.md`, {dt.date.today().isoformat()}, "
        f"commit {git_commit()}, {cpu_model()}, one core. Errors in percent.",
        "",
    ]
    lines += _free_section()
    lines += _cost_section()
    lines += _towed_section()
    lines += _plate_section()
    lines += ["", f"Study: {time.perf_counter() - t0:.0f} s.", ""]
    return lines


if __name__ == "__main__":
    sys.exit(section_main(__doc__, HEADING, make))
