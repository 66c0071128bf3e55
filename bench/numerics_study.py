"""Numerics of the panel method: the suction's convergence, the shedding schemes, the vortex core and
the frozen far wake. Prints a Markdown section; ``--update FILE`` replaces it in FILE
(docs/BENCHMARKS.md). About 5 minutes on one core.

Every table compares with exact theory (Garrick, Wagner, Theodorsen, small-amplitude linear theory of
the waving plate) or with a converged reference run, named in its caption. The plate cases are towed
at U = 1 m/s (chord 1 m, k = omega b / U) with the far wake never frozen (cutoff 1000 L) unless the
table is about the freeze.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))  # the test tools (tests/support)

from flexswim.fmu.model import linear  # noqa: E402
from flexswim.fmu.model.gaits import RigidPlate  # noqa: E402
from flexswim.fmu.model.panel import BodyState, VortexFlow  # noqa: E402
from flexswim.fmu.model.schema import Spec  # noqa: E402
from flexswim.fmu.model.simulation import Simulation  # noqa: E402
from flexswim.fmu.model.steady import run as _steady_run  # noqa: E402
from flexswim.fmu.model.theory import (  # noqa: E402
    garrick_heave_thrust_coefficient,
    theodorsen_lift,
    wagner,
)


def steady_run(spec: Spec, **options) -> dict:
    """steady.run's result document (the tables read it by field name)."""
    return _steady_run(spec, **options).document()


from mdsection import section_main  # noqa: E402
from support.physics import RHO, freeze_case, harmonic, last_period, plate_spec, run_periods  # noqa: E402

HEADING = "## Panel-method numerics (bench/numerics_study.py)"
H0 = 0.0025  # heave amplitude (m): h0/b = 0.005, the linear limit
RESOLUTIONS = [(20, 40), (40, 80), (80, 160), (80, 320), (160, 320)]


def pct(x: float, digits: int = 2) -> str:
    return f"{100 * x:+.{digits}f} %"


def heaving_plate(k: float, panels: int, spp: int, periods: int = 8, **numerics) -> dict[str, float]:
    """Errors against Garrick of the mean thrust (suction included) of a heaving plate, last period:
    with the node-vortex suction ("thrust") and with the impulse force ("impulse", the former
    suction route: impulse minus pressure, whose sum with the pressure is the impulse force)."""
    spec = plate_spec(k, heave=H0, panels=panels, spp=spp, leading_edge_suction=True, **numerics)
    sim = run_periods(spec, periods)
    exact = garrick_heave_thrust_coefficient(k, H0 / 0.5) * 0.5 * RHO
    out = {name: float(last_period(sim, name)[1].mean()) / exact - 1 for name in ("thrust", "impulse_x")}
    out["lift"] = abs(harmonic(sim, "lateral_force"))
    out["raw"] = float(last_period(sim, "thrust")[1].mean())
    return out


def garrick_tables() -> list[str]:
    out = [
        "### Leading-edge suction: heaving plate against Garrick",
        "",
        "Pure heave h0/b = 0.005 (the linear limit), 8 periods, mean thrust of the last one against",
        "Garrick's C_T. The suction is the in-plane Kutta-Joukowski force on the node vortices",
        "(fmu/model/panel.py); the former suction, the impulse force minus the pressure force, is shown",
        "for comparison (on a flat plate in heave that thrust is the impulse force).",
        "",
        "| k | suction | vortex core | " + " | ".join(f"{n} panels, T/{s}" for n, s in RESOLUTIONS) + " |",
        "|---|---|---|" + "---|" * len(RESOLUTIONS),
    ]
    spread = 0.0
    for k in (0.5, 1.0, 2.0):
        rows = {}
        for core in (0.02, 0.002):
            rows[core] = [heaving_plate(k, n, s, vortex_core=core) for n, s in RESOLUTIONS]
        spread = max(
            spread, max(abs(a["thrust"] - b["thrust"]) for a, b in zip(rows[0.02], rows[0.002], strict=True))
        )
        out.append(
            f"| {k:g} | node vortices | 0.02 L (default) | "
            + " | ".join(pct(r["thrust"]) for r in rows[0.02])
            + " |"
        )
        for core in (0.02, 0.002):
            out.append(
                f"| {k:g} | impulse - pressure (former) | {core:g} L | "
                + " | ".join(pct(r["impulse_x"]) for r in rows[core])
                + " |"
            )
        pt = [heaving_plate(k, n, s, vortex_core=0.02, shedding="point") for n, s in RESOLUTIONS]
        out.append(
            f"| {k:g} | node vortices, point shedding | 0.02 L | "
            + " | ".join(pct(r["thrust"]) for r in pt)
            + " |"
        )
    out += [
        "",
        "The node-vortex suction with a 0.002 L core differs from the 0.02 L one by at most",
        f"{100 * spread:.4f} % of Garrick's value over this table: it does not depend on the core. Its",
        "error is the node-vortex lattice's first-order error in 1/N (it halves per doubling of the",
        "panels; the time step does not move it); the former suction converged at first order in dt",
        "towards a core-dependent limit.",
        "",
    ]
    return out


def time_step_table() -> list[str]:
    steps = (40, 80, 160, 320, 640)
    out = [
        "### The suction's convergence in the time step (80 panels, k = 2, h0/b = 0.005, 5 periods)",
        "",
        "| suction | vortex core | " + " | ".join(f"T/{s}" for s in steps) + " |",
        "|---|---|" + "---|" * len(steps),
    ]
    for core in (0.02, 1e-5):
        r = [heaving_plate(2.0, 80, s, periods=5, vortex_core=core) for s in steps]
        if core == 0.02:
            out.append("| node vortices | 0.02 L | " + " | ".join(pct(x["thrust"], 3) for x in r) + " |")
        out.append(
            f"| impulse - pressure | {core:g} L | " + " | ".join(pct(x["impulse_x"]) for x in r) + " |"
        )
    out += [
        "",
        "Why the former suction converged at first order: it differences the wake's positions, and each",
        "young vortex's velocity changes on the time scale dt as the lattice at the trailing edge grows by",
        "one vortex a step, so the multistep convection errs by O(dt) per young vortex (Adams-Bashforth 2",
        "instead of 3 moved it by 0.7 % at T/80); the body solution itself converges fast (the mean square",
        "of the head's node vortex changed by 0.09, 0.03, 0.01, 0.002 % per halving of dt from T/40).",
        "",
    ]
    return out


def wagner_run(panels: int, shedding: str, s_end: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """Lift / (2 pi alpha) after an impulsive start at 1 degree, U dt = c / panels."""
    alpha, dt = math.radians(1.0), 1.0 / panels
    plate = RigidPlate(1.0, 0.0, 0.0, 0.0, 0.5, panels, incidence=alpha)
    flow = VortexFlow(1.0, RHO, 0.02, 1e9, shedding=shedding)
    x, y, u, v = plate.shape(0.0, 0.0)
    flow.start(BodyState(x, y, u + 1.0, v))
    s, cl = [], []
    for n in range(1, int(s_end / (2 * dt)) + 1):
        t = n * dt
        flow.convect_wake(dt)
        b = BodyState(x + t, y, u + 1.0, v)
        sol = flow.solve(b, t)
        flow.commit(b, sol)
        s.append(2 * t)
        cl.append(sol.force_pressure[1] / (0.5 * RHO) / (2 * math.pi * alpha))
    return np.array(s), np.array(cl)


def shedding_tables() -> list[str]:
    probe = np.array([1.0, 2.0, 5.0, 10.0, 20.0, 50.0])
    out = [
        "### Shedding schemes: segment (default) and point (the paper's)",
        "",
        "Point shedding: one point vortex a step, free at once, a quarter of the trailing edge's last",
        "displacement behind it (Katz & Plotkin's 0.2-0.3; 1/4 is the lumped-vortex rule).",
        "",
        "Impulsive start at 1 degree, U dt = c/N: lift error against Wagner's function (exact) at",
        "s = 2 U t / c:",
        "",
        "| scheme | panels | " + " | ".join(f"s = {p:g}" for p in probe) + " |",
        "|---|---|" + "---|" * len(probe),
    ]
    for shedding in ("segment", "point"):
        for n in (20, 40, 80):
            s, ratio = wagner_run(n, shedding)
            idx = [int(np.argmin(abs(s - p))) for p in probe]
            err = ratio[idx] / wagner(s[idx]) - 1
            out.append(f"| {shedding} | {n} | " + " | ".join(pct(e) for e in err) + " |")
    out += [
        "",
        "Theodorsen, heave h0/c = 0.01 or pitch 1 degree about the quarter chord, 8 periods: largest error",
        "over k = 0.25, 0.5, 1, 2 of the lift amplitude / phase:",
        "",
        "| scheme | 20 panels, T/40 | 80, T/40 | 80, T/160 |",
        "|---|---|---|---|",
    ]
    for shedding in ("segment", "point"):
        cells = []
        for n, spp in ((20, 40), (80, 40), (80, 160)):
            amp = ph = 0.0
            for k in (0.25, 0.5, 1.0, 2.0):
                for heave, pitch in ((0.01, 0.0), (0.0, 1.0)):
                    spec = plate_spec(
                        k, heave=heave, pitch=pitch, phase=0.0, panels=n, spp=spp, shedding=shedding
                    )
                    got = harmonic(run_periods(spec, 8), "lateral_force")
                    exact = theodorsen_lift(k, 1.0, 1.0, RHO, heave, math.radians(pitch), 0.25)
                    amp = max(amp, abs(abs(got) / abs(exact) - 1))
                    ph = max(ph, abs(math.degrees(np.angle(got / exact))))
            cells.append(f"{100 * amp:.2f} % / {ph:.2f} deg")
        out.append(f"| {shedding} | " + " | ".join(cells) + " |")
    out += [
        "",
        "Point against segment scheme, heaving plate k = 1, h0/b = 0.005, dt = T/(2N): relative difference",
        "(point - segment) of the mean thrust (suction included) and of the lift amplitude:",
        "",
        "| panels | thrust | lift amplitude | segment's thrust error vs Garrick |",
        "|---|---|---|---|",
    ]
    for n in (20, 40, 80, 160):
        seg = heaving_plate(1.0, n, 2 * n)
        pt = heaving_plate(1.0, n, 2 * n, shedding="point")
        out.append(
            f"| {n} | {pct(pt['raw'] / seg['raw'] - 1)} | {pct(pt['lift'] / seg['lift'] - 1)} "
            f"| {pct(seg['thrust'])} |"
        )
    out += [
        "",
        "Free swimmer at the schema defaults (A* = 0.2, C_P = 0, M = 100 kg/m), St at steady state:",
        "",
        "| scheme | 20 panels, T/40 | 40 panels, T/80 |",
        "|---|---|---|",
    ]
    for shedding in ("segment", "point"):
        cells = []
        for n, spp in ((20, 40), (40, 80)):
            num = {"shedding": shedding, "panels": n, "steps_per_period": spp}
            res = steady_run(Spec.model_validate({"numerics": num}))
            cells.append(f"{res['St']:.5f}{'' if res['converged'] else ' (not converged)'}")
        out.append(f"| {shedding} | " + " | ".join(cells) + " |")
    out += [
        "",
        "The point scheme converges to the default one, slowly (about N^-0.6 with U dt / panel length",
        "fixed), and its error grows when U dt shrinks against the panel length (Theodorsen at 80 panels:",
        "T/160 is worse than T/40), which the segment scheme's lattice-consistent start avoids.",
        "",
    ]
    return out


def swimmer_suction_table() -> list[str]:
    out = [
        "### Suction of a waving swimmer against linear theory",
        "",
        "Towed wave swimmer, A* = 0.005, 12 periods, dt = T/(2N); mean suction against small-amplitude",
        "linear theory (fmu/model/linear.py):",
        "",
        "| U [m/s] | suction | 20 panels | 40 | 80 | 2 S(80) - S(40) |",
        "|---|---|---|---|---|---|",
    ]
    for U in (0.4, 0.7):
        rows: dict[str, list[float]] = {"node vortices": [], "impulse - pressure (former)": []}
        exact = None
        for n in (20, 40, 80):
            spec = Spec.model_validate(
                {
                    "gait": {"amplitude": 0.005},
                    "motion": {"type": "towed", "speed": U},
                    "numerics": {"panels": n, "steps_per_period": 2 * n, "leading_edge_suction": True},
                }
            )
            exact = linear.swimmer_forces(spec, U)[0].suction
            sim = run_periods(spec, 12)
            r = sim.records()
            seg = slice(-2 * n, None)
            rows["node vortices"].append(r["suction_x"][seg].mean() / exact - 1)
            rows["impulse - pressure (former)"].append(
                (r["impulse_x"][seg] - r["pressure_x"][seg]).mean() / exact - 1
            )
        for name, e in rows.items():
            out.append(
                f"| {U:g} | {name} | " + " | ".join(pct(x) for x in e) + f" | {pct(2 * e[2] - e[1])} |"
            )
    out.append("")
    return out


def towed_swimmer(spp: int, speed: float = 0.7, periods: int = 20, **numerics) -> float:
    """Mean thrust (N/m) of the last two of ``periods`` periods, towed wave swimmer, A* = 0.2."""
    spec = Spec.model_validate(
        {"motion": {"type": "towed", "speed": speed}, "numerics": {"steps_per_period": spp, **numerics}}
    )
    sim = Simulation(spec)
    sim.advance(periods * spec.period)
    return float(sim.record("thrust")[-2 * spp :].mean())


def core_tables() -> list[str]:
    steps = (40, 80, 160)
    slope = (towed_swimmer(40, 0.75) - towed_swimmer(40, 0.65)) / 0.1
    out = [
        "### Vortex core",
        "",
        "The plate checks (above) no longer depend on the core. What does: the rolled-up wake of the",
        "swimmer. Towed wave swimmer, A* = 0.2, U = 0.7 m/s (near its zero-thrust speed), 20 periods,",
        "wake cutoff 10 L: mean pressure thrust [N/m], and in brackets the error in the zero-thrust",
        "speed it implies against the finest entry of the default row, dU/U = dT / (|dT/dU| U),",
        f"dT/dU = {slope:.1f} N/m per m/s (T/40, 0.65 to 0.75 m/s):",
        "",
        "| vortex core | " + " | ".join(f"T/{s}" for s in steps) + " |",
        "|---|" + "---|" * len(steps),
    ]
    rows = {}
    for label in ("0.01 L", "0.02 L (default)", "0.04 L", "1 U dt", "2 U dt"):
        vals = []
        for spp in steps:
            core = float(label.split()[0])
            if "dt" in label:
                core *= 0.7 / spp  # U dt in body lengths (L = 1 m, f = 1 Hz)
            vals.append(towed_swimmer(spp, vortex_core=core))
        rows[label] = vals
    ref = rows["0.02 L (default)"][-1]
    for label, vals in rows.items():
        cells = [f"{v:.4f} ({pct((v - ref) / abs(slope) / 0.7)})" for v in vals]
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    out += [
        "",
        "Free swimmer at the schema defaults (A* = 0.2, C_P = 0, M = 100 kg/m), St at steady state:",
        "",
        "| vortex core | T/40 | T/80 |",
        "|---|---|---|",
    ]
    for core in (0.01, 0.02, 0.04):
        cells = []
        for spp in (40, 80):
            res = steady_run(
                Spec.model_validate({"numerics": {"steps_per_period": spp, "vortex_core": core}})
            )
            cells.append(f"{res['St']:.5f}{'' if res['converged'] else ' (not converged)'}")
        out.append(f"| {core:g} L | " + " | ".join(cells) + " |")
    out += [
        "",
        "A core proportional to U dt shrinks with the time step, so it adds its own drift to the time",
        "step's: its thrust moves 1.3 to 1.8 times more per halving of dt than with a core fixed in body",
        "lengths. Halving or doubling the fixed 0.02 L moves the zero-thrust speed by about 0.1 % and the",
        "free swimmer's St by 0.01 %, so the default stays 0.02 L (about one wake spacing U dt at the",
        "default T/40, which keeps the blob sheet smooth).",
        "",
    ]
    return out


def freeze_table() -> list[str]:
    out = [
        "### Freezing the far wake",
        "",
        "Heaving plate with suction, k = 2, h0/b = 0.02, default numerics (20 panels, T/40, core 0.02 L):",
        "period means with the wake frozen beyond 10 L against beyond 40 L (the first vortices freeze in",
        "period 7):",
        "",
        "| period | thrust, cutoff 10 L | 40 L | difference | impulse force x, 10 L | 40 L | difference |",
        "|---|---|---|---|---|---|---|",
    ]
    means = {}
    for cutoff in (10.0, 40.0):
        sim = freeze_case(cutoff)
        r = sim.records()
        means[cutoff] = [r[q][1:].reshape(12, 40).mean(axis=1) for q in ("thrust", "impulse_x")]
    (a, ai), (b, bi) = means[10.0], means[40.0]
    for p in (5, 6, 7, 8, 9, 12):
        i = p - 1
        out.append(
            f"| {p} | {a[i]:.5f} | {b[i]:.5f} | {pct(a[i] / b[i] - 1, 4)} | {ai[i]:.5f} | {bi[i]:.5f} "
            f"| {pct(ai[i] / bi[i] - 1, 3)} |"
        )
    short = towed_swimmer(40, speed=1.0, periods=40, wake_cutoff=10.0)
    long = towed_swimmer(40, speed=1.0, periods=40, wake_cutoff=40.0)
    out += [
        "",
        f"Towed wave swimmer (A* = 0.2, U = 1 m/s, 40 periods): mean thrust {short:.4f} N/m with the 10 L",
        f"cutoff, {long:.4f} N/m with 40 L ({pct(short / long - 1, 3)}).",
        "",
    ]
    return out


SPREAD_CODE = """
import sys
sys.path.insert(0, {tests!r}); sys.path.insert(0, {bench!r})
from numerics_study import heaving_plate, towed_swimmer
print(repr(heaving_plate(2.0, 80, 160, vortex_core=0.02)["raw"]), repr(towed_swimmer(40)),
      repr(towed_swimmer(40, speed=1.0, periods=40)))
"""


def spread_table() -> list[str]:
    """The same runs with and without numba's fastmath (the kernels' summation order)."""
    code = SPREAD_CODE.format(tests=str(ROOT / "tests"), bench=str(ROOT / "bench"))
    got = {}
    for flag in ("1", "0"):
        env = dict(os.environ, FLEXSWIM_FASTMATH=flag)
        done = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        got[flag] = [float(v) for v in done.stdout.split()]
    names = (
        "heaving plate k = 2, 80 panels, T/160 (thrust)",
        "towed swimmer A* = 0.2, U = 0.7 m/s, 20 periods (thrust)",
        "towed swimmer A* = 0.2, U = 1 m/s, 40 periods, wake frozen (thrust)",
    )
    out = [
        "### Machine-to-machine spread (fastmath on against off)",
        "",
        "| case | fastmath | no fastmath | relative difference |",
        "|---|---|---|---|",
    ]
    for name, a, b in zip(names, got["1"], got["0"], strict=True):
        out.append(f"| {name} | {a:.10g} | {b:.10g} | {abs(a - b) / abs(b):.1e} |")
    out.append("")
    return out


def section() -> list[str]:
    t0 = time.perf_counter()
    out = [HEADING, ""]
    for part in (
        garrick_tables,
        time_step_table,
        swimmer_suction_table,
        shedding_tables,
        core_tables,
        freeze_table,
        spread_table,
    ):
        out += part()
        print(f"[{part.__name__} done, {time.perf_counter() - t0:.0f} s]", file=sys.stderr, flush=True)
    out.append(f"Whole study: {time.perf_counter() - t0:.0f} s.")
    return out


if __name__ == "__main__":
    raise SystemExit(section_main(__doc__, HEADING, section))
