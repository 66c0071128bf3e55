"""The body-lattice study: error against exact theory, convergence order and wall time per lattice.

    python bench/lattice_study.py --update docs/BENCHMARKS.md      (part of `make bench`)

Lattices: "node" (the previous default: node vortices, midpoint collocation, segment shedding),
"paper" (node vortices with the paper's point shedding) and "quarter" (the default since 0.3.0:
lumped vortices at the quarter points, the wake's lattice view; fmu/model/quarter.py). Cases, each
against an exact reference, with dt = T / (2N) (the time step scaled with the elements):

- heaving plate, h0/b = 0.005 (the linear limit), k = 0.5, 1, 2, 8 periods, suction on: the lift
  amplitude against Theodorsen, the mean thrust against Garrick;
- towed wave swimmer, A* = 0.001, sigma = omega L / U = 5, 2 pi, 15 (and A* = 0.005 at 2 pi), 12
  periods: the mean pressure thrust and the lateral-force amplitude against linear theory
  (fmu/model/linear.py);
- free swimmer, no drag: St/A* at A* = 0.01 against linear theory's p; St at A* = 0.2 (C_P = 0,
  0.01, 0.1) against the Richardson extrapolation of the two finest lattices (first order: 2 F(80)
  - F(40));
- the default case's wall time (A* = 0.2, C_P = 0.01), the previous default and the new one in the
  same run, and the new default's time step study.

Orders are log2 of successive error ratios (or of successive differences where the reference is an
extrapolation). Wall times are in one process, numba warm, one core.
"""

from __future__ import annotations

import datetime as dt
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from flexswim.fmu.model.linear import linear_result, p_limit  # noqa: E402
from flexswim.fmu.model.schema import Spec  # noqa: E402
from flexswim.fmu.model.simulation import Simulation  # noqa: E402
from flexswim.fmu.model.steady import first_harmonic, run  # noqa: E402
from flexswim.fmu.model.theory import garrick_heave_thrust_coefficient, theodorsen_lift  # noqa: E402
from mdsection import cpu_model, git_commit, section_main  # noqa: E402
from support.physics import RHO, harmonic, last_period, plate_spec, run_periods  # noqa: E402

HEADING = "## Body lattice study (bench/lattice_study.py)"
LATTICES = {
    "node": {"lattice": "node", "shedding": "segment"},
    "paper": {"lattice": "node", "shedding": "point"},
    "quarter": {"lattice": "quarter"},
}
PLATE_N = (10, 20, 40, 80, 160)
TOWED_N = (10, 20, 40, 80, 160)
FREE_N = (20, 40, 80)


def _order(errors: list[float]) -> list[str]:
    out = [""]
    for a, b in zip(errors[:-1], errors[1:], strict=True):
        out.append(f"{math.log2(abs(a / b)):.2f}" if a and b else "")
    return out


def plate(k: float, n: int, lattice: dict) -> tuple[float, float, float]:
    """(lift amplitude error, thrust error, wall s) of the heaving plate."""
    h0 = 0.0025
    t = time.perf_counter()
    sim = run_periods(plate_spec(k, heave=h0, panels=n, spp=2 * n, leading_edge_suction=True, **lattice), 8)
    wall = time.perf_counter() - t
    exact = theodorsen_lift(k, 1.0, 1.0, RHO, h0, 0.0, 0.25)
    _, fx = last_period(sim, "thrust")
    thrust = fx.mean() / (0.5 * RHO) / garrick_heave_thrust_coefficient(k, h0 / 0.5) - 1
    return abs(harmonic(sim, "lateral_force")) / abs(exact) - 1, thrust, wall


def towed(sigma: float, n: int, lattice: dict, a_star: float = 0.001) -> tuple[float, float, float]:
    """(pressure thrust error, lateral-force amplitude error, wall s) of the towed wave swimmer; no
    far-wake freeze and a vortex core of 0.005 L, as in tests/fmu/model/test_quarter.py (the core at
    least the wake's vortex spacing U dt: the blob overlap condition)."""
    U = 2 * math.pi / sigma
    doc = {"gait": {"amplitude": a_star}, "motion": {"type": "towed", "speed": U}}
    lin = linear_result(Spec.model_validate({**doc, "numerics": {"method": "linear"}}))
    spp, periods = 2 * n, 12
    num = {"panels": n, "steps_per_period": spp, "wake_cutoff": 1000.0, "vortex_core": 0.005, **lattice}
    spec = Spec.model_validate({**doc, "numerics": num})
    t = time.perf_counter()
    sim = Simulation(spec)
    for _ in range(periods * spp):
        sim.step()
    wall = time.perf_counter() - t
    r = sim.records()
    seg = slice(1 + (periods - 1) * spp, 1 + periods * spp)
    lift = abs(first_harmonic(r["t"][seg], r["lateral_force"][seg], 2 * math.pi))
    lift_lin = lin.lift_coefficient_amplitude * 0.5 * RHO * U * U
    return float(r["thrust"][seg].mean()) / lin.thrust - 1, lift / lift_lin - 1, wall


NOISY = " (n)"  # marks a St that is the mean of a stationary but noisy run (see the table's note)


def free(
    n: int, lattice: dict, a_star: float, cp: float = 0.0, spp: int | None = None, tolerance: float = 1e-5
) -> tuple[float, float, str]:
    """(St, wall s, mark) of the free swimmer (dt = T / spp, default T / (2N)). A run judged
    stationary but noisy at that tolerance gives the mean of its last 20 periods, marked NOISY; any
    other failure stops the study."""
    num = {"panels": n, "steps_per_period": spp or 2 * n, "tolerance": tolerance, **lattice}
    spec = Spec.model_validate({"gait": {"amplitude": a_star}, "drag": {"cp": cp}, "numerics": num})
    r = run(spec)
    noisy = not r.converged and r.St is not None and "stationary but noisy" in (r.failure or "")
    if not (r.converged or noisy):
        raise RuntimeError(f"free swimmer N = {n}, A* = {a_star}, C_P = {cp}: {r.failure}")
    return float(r.St), float(r.wall_time), NOISY if noisy else ""


def _plate_section() -> list[str]:
    out = [
        "Heaving plate, h0/b = 0.005, suction on, dt = T/(2N), 8 periods: error of the lift amplitude "
        "against Theodorsen / of the mean thrust against Garrick (order from successive errors), wall time.",
        "",
        "| lattice | k | " + " | ".join(f"N = {n}" for n in PLATE_N) + " | orders (lift) | orders (thrust) |",
        "|---|---|" + "---|" * len(PLATE_N) + "---|---|",
    ]
    for name, lat in LATTICES.items():
        for k in (0.5, 1.0, 2.0):
            rows = [plate(k, n, lat) for n in PLATE_N]
            cells = [f"{100 * a:+.3f} / {100 * b:+.3f} % ({w:.1f} s)" for a, b, w in rows]
            ol = ", ".join(_order([a for a, _, _ in rows])[1:])
            ot = ", ".join(_order([b for _, b, _ in rows])[1:])
            out.append(f"| {name} | {k:g} | " + " | ".join(cells) + f" | {ol} | {ot} |")
            print(out[-1], flush=True)
    return out


def _towed_section() -> list[str]:
    out = [
        "",
        "Towed wave swimmer, A* = 0.001 (and 0.005 at sigma = 2 pi), dt = T/(2N), 12 periods, no far-wake "
        "freeze, vortex core 0.005 L: error of the mean pressure thrust / of the lateral-force amplitude "
        "against linear theory. At A* = 0.005 the errors also hold the forces' finite-amplitude departure "
        "from linear theory (independent of N, growing as A*^2: test_quarter.py), a floor below which "
        "they stop shrinking.",
        "",
        "| lattice | sigma, A* | "
        + " | ".join(f"N = {n}" for n in TOWED_N)
        + " | orders (thrust) | orders (lateral) |",
        "|---|---|" + "---|" * len(TOWED_N) + "---|---|",
    ]
    cases = [(5.0, 0.001), (2 * math.pi, 0.001), (15.0, 0.001), (2 * math.pi, 0.005)]
    for name in ("node", "quarter"):
        for sigma, a_star in cases:
            rows = [towed(sigma, n, LATTICES[name], a_star) for n in TOWED_N]
            cells = [f"{100 * a:+.3f} / {100 * b:+.3f} % ({w:.1f} s)" for a, b, w in rows]
            ot = ", ".join(_order([a for a, _, _ in rows])[1:])
            ol = ", ".join(_order([b for _, b, _ in rows])[1:])
            out.append(f"| {name} | {sigma:.3g}, {a_star:g} | " + " | ".join(cells) + f" | {ot} | {ol} |")
            print(out[-1], flush=True)
    return out


def _free_section() -> list[str]:
    p = p_limit(Spec.model_validate({"gait": {"amplitude": 0.01}}))
    out = [
        "",
        f"Free swimmer, tolerance 1e-5, dt = T/(2N) (T/40 at 20): St/A* at A* = 0.01 against linear theory's "
        f"p = {p:.5f}; St at A* = 0.2 against the first-order extrapolation 2 St(80) - St(40), and the order "
        "of the successive differences.",
        "",
        "| lattice | case | "
        + " | ".join(f"N = {n}" for n in FREE_N)
        + " | reference | order of differences |",
        "|---|---|" + "---|" * len(FREE_N) + "---|---|",
    ]
    for name in ("node", "quarter"):
        rows = [free(n, LATTICES[name], 0.01) for n in FREE_N]
        cells = [f"{s / 0.01:.5f}{m} ({100 * (s / 0.01 / p - 1):+.3f} %, {w:.1f} s)" for s, w, m in rows]
        out.append(f"| {name} | A* = 0.01, St/A* | " + " | ".join(cells) + f" | p = {p:.5f} | |")
        print(out[-1], flush=True)
        for cp in (0.0, 0.01, 0.1):
            rows = [free(n, LATTICES[name], 0.2, cp) for n in FREE_N]
            st = [s for s, _, _ in rows]
            ref = 2 * st[-1] - st[-2]
            cells = [f"{s:.5f}{m} ({100 * (s / ref - 1):+.3f} %, {w:.1f} s)" for s, w, m in rows]
            order = math.log2(abs((st[0] - st[1]) / (st[1] - st[2]))) if st[1] != st[2] else math.nan
            out.append(
                f"| {name} | A* = 0.2, C_P = {cp:g}, St | "
                + " | ".join(cells)
                + f" | {ref:.5f} | {order:.2f} |"
            )
            print(out[-1], flush=True)
    out += [
        "",
        f"{NOISY.strip()}: stationary but noisy at the tolerance 1e-5 (no significant drift over the last 20 "
        "periods, their standard error above 1e-5): the mean of those periods.",
    ]
    return out


def _default_section() -> list[str]:
    old = {"panels": 20, "steps_per_period": 40, "lattice": "node", "shedding": "segment"}
    specs = {
        "previous default (node, 20 panels, T/40)": Spec.model_validate(
            {"drag": {"cp": 0.01}, "numerics": old}
        ),
        "default (quarter, 20 elements, T/40)": Spec.model_validate({"drag": {"cp": 0.01}}),
    }
    out = [
        "",
        "One default case to steady state (A* = 0.2, C_P = 0.01, M = 100 kg/m, tolerance 1e-3), "
        "in one process, numba warm, the two measured alternately (5 each):",
        "",
        "| numerics | St | periods | wall time, median of 5 | runs |",
        "|---|---|---|---|---|",
    ]
    for spec in specs.values():
        run(spec.model_copy(update={"numerics": spec.numerics.model_copy(update={"max_periods": 2})}))
    times: dict[str, list[float]] = {k: [] for k in specs}
    last = {}
    for _ in range(5):
        for label, spec in specs.items():
            r = run(spec)
            times[label].append(float(r.wall_time))
            last[label] = r
    for label, ts in times.items():
        r = last[label]
        runs = ", ".join(f"{x:.2f}" for x in ts)
        out.append(f"| {label} | {r.St:.5f} | {r.periods} | {statistics.median(ts):.2f} s | {runs} |")
        print(out[-1], flush=True)
    out += [
        "",
        "Time step at the default lattice (20 elements; C_P = 0.01, tolerance 1e-5): St against T/80.",
        "",
    ]
    out += ["| steps per period | St | against T/80 |", "|---|---|---|"]
    sts = {spp: free(20, LATTICES["quarter"], 0.2, 0.01, spp)[0] for spp in (16, 20, 30, 40, 80)}
    for spp, s in sts.items():
        out.append(f"| {spp} | {s:.6f} | {100 * (s / sts[80] - 1):+.4f} % |")
    return out


def make() -> list[str]:
    t0 = time.perf_counter()
    commit, cpu = git_commit(), cpu_model()
    lines = [
        HEADING,
        "",
        f"`python bench/lattice_study.py --update docs/BENCHMARKS.md`, {dt.date.today().isoformat()}, commit "
        f"{commit}, {cpu}, one core per run. Errors in percent; wall times per run in parentheses.",
        "",
    ]
    lines += _default_section()
    lines += ["", *_plate_section()]
    lines += _towed_section()
    lines += _free_section()
    lines += ["", f"Study: {time.perf_counter() - t0:.0f} s.", ""]
    np.seterr(all="ignore")
    return lines


if __name__ == "__main__":
    sys.exit(section_main(__doc__, HEADING, make))
