"""Benchmarks and resolution studies; writes a Markdown report (``make bench`` -> docs/BENCHMARKS.md).

Timings are medians of repeated runs in one process (after JIT compilation), on one core; the
machine is shared and noisy, so compare ratios within one report, not across reports.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from flexswim.fmu.model import steady
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.simulation import Simulation
from flexswim.fmu.model.vortex import add_induced_velocity


def run(spec: Spec, **options) -> dict:
    """steady.run's result document (the tables read it by field name)."""
    return steady.run(spec, **options).document()


def median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def kernel_throughput(n: int, repeats: int = 5) -> float:
    rng = np.random.default_rng(1)
    x, y, g = rng.random(n), rng.random(n), rng.standard_normal(n)
    u, v = np.zeros(n), np.zeros(n)
    add_induced_velocity(x, y, x, y, g, 1e-4, u, v)
    inner = max(1, int(3e8 / n**2))

    def calls():
        for _ in range(inner):
            add_induced_velocity(x, y, x, y, g, 1e-4, u, v)

    t, _ = median_time(calls, repeats)
    return inner * n * n / t


def towed_100_periods() -> float:
    spec = Spec.model_validate({"motion": {"type": "towed", "speed": 1.0}})
    Simulation(spec).advance(2.0)  # compile
    t, _ = median_time(lambda: Simulation(spec).advance(100.0 * spec.period), 3)
    return t


def jit_times() -> tuple[float, float]:
    """Import-and-first-step time of a fresh process: with an empty numba cache, then with it warm."""
    code = (
        "import time; t=time.perf_counter();"
        "from flexswim.fmu.model.schema import Spec; from flexswim.fmu.model.simulation import Simulation;"
        "s=Simulation(Spec.model_validate({'motion':{'type':'towed'}})); s.step(); s.step();"
        "print(time.perf_counter()-t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = [float(subprocess.check_output([sys.executable, "-c", code], env=env)) for _ in range(2)]
    return out[0], out[1]


def free_case(**changes) -> dict:
    spec = {"gait": {"amplitude": 0.2}, "drag": {"cp": 0.01}, "body": {"mass": 100.0, "length": 1.0}}
    for path, value in changes.items():
        section, field = path.split("__")
        spec.setdefault(section, {})[field] = value
    return run(Spec.model_validate(spec))


def defaults_case(**numerics) -> dict:
    spec = {"numerics": numerics} if numerics else {}
    return run(Spec.model_validate(spec))


def _towed_wave(sigma: float, panels: int, spp: int, periods: int = 12) -> tuple[float, float]:
    """(mean thrust, first-harmonic lateral force amplitude) of the last of ``periods`` periods of a
    towed wave swimmer, A* = 0.005, L = 1 m, f = 1 Hz, at U = omega L / sigma."""
    from flexswim.fmu.model.steady import first_harmonic

    U = 2 * np.pi / sigma
    spec = Spec.model_validate(
        {
            "gait": {"amplitude": 0.005},
            "motion": {"type": "towed", "speed": U},
            "numerics": {"panels": panels, "steps_per_period": spp},
        }
    )
    sim = Simulation(spec)
    for _ in range(periods * spp):
        sim.step()
    r = sim.records()
    seg = slice(1 + (periods - 1) * spp, 1 + periods * spp)
    return float(r["thrust"][seg].mean()), abs(
        first_harmonic(r["t"][seg], r["lateral_force"][seg], 2 * np.pi)
    )


def linear_result(spec: Spec) -> dict:
    from flexswim.fmu.model import linear

    return linear.linear_result(spec).document()


def linear_theory_section() -> list[str]:
    """The panel method against exact small-amplitude theory (fmu/model/linear.py), and its speed."""
    from flexswim.fmu.model.linear import p_limit

    out = ["## Small-amplitude linear theory and the panel method's convergence to it", ""]
    spec = Spec.model_validate({"gait": {"amplitude": 0.01}, "numerics": {"method": "linear"}})
    run(spec)
    t_lin, _ = median_time(lambda: run(spec), 20)
    cmd = [str(Path(sys.executable).parent / "flexswim"), "simulate", "--method", "linear", "--amplitude"]
    cmd += ["0.01", "--cp", "0", "--json"]
    t_cli, _ = median_time(lambda: subprocess.run(cmd, capture_output=True, check=True), 5)
    imp = [
        sys.executable,
        "-c",
        "import flexswim.clients.cli, flexswim.fmu.model.steady, flexswim.fmu.model.linear",
    ]
    t_imp, _ = median_time(lambda: subprocess.run(imp, capture_output=True, check=True), 5)
    bare = [sys.executable, "-c", "import numpy, pydantic"]
    t_bare, _ = median_time(lambda: subprocess.run(bare, capture_output=True, check=True), 5)
    out += [
        "| quantity | value | target |",
        "|---|---|---|",
        f"| `run(spec)`, method linear, in process, median of 20 | {1e3 * t_lin:.1f} ms | < 100 ms |",
        f"| `flexswim simulate --method linear --amplitude 0.01 --cp 0 --json`, whole command (median of 5) "
        f"| {t_cli:.2f} s | < 0.1 s |",
        f"| of which: a fresh Python importing the CLI, its libraries, median of 5 | {t_imp:.2f} s | |",
        f"| a fresh Python importing numpy and pydantic only, median of 5 | {t_bare:.2f} s | |",
        "",
        "Towed wave swimmer, A* = 0.005 (the linear limit), L = 1 m, f = 1 Hz, U = omega L / sigma, 12",
        "periods; relative error of the period-mean pressure thrust / the lateral-force amplitude against",
        "linear theory, and the first-order Richardson extrapolation 2 e(80) - e(40) (right for the node",
        "lattice, which converges at first order in 1/N; the default quarter lattice converges faster, and",
        "at A* = 0.005 its errors also hold the finite amplitude's part: 'Body lattice study'):",
        "",
        "| sigma | linear thrust [N/m] | 20 panels, T/40 | 40, T/80 | 80, T/160 | extrapolated |",
        "|---|---|---|---|---|---|",
    ]
    for sigma in (3.0, 5.0, 2 * np.pi, 10.0, 15.0, 20.0):
        lin = linear_result(
            Spec.model_validate(
                {
                    "gait": {"amplitude": 0.005},
                    "motion": {"type": "towed", "speed": 2 * np.pi / sigma},
                    "numerics": {"method": "linear"},
                }
            )
        )
        q = 0.5 * 1000.0 * (2 * np.pi / sigma) ** 2
        errs = []
        for n, spp in ((20, 40), (40, 80), (80, 160)):
            thrust, lift = _towed_wave(sigma, n, spp)
            errs.append((thrust / lin["thrust"] - 1, lift / (q * lin["lift_coefficient_amplitude"]) - 1))
        ext = tuple(2 * b - a for a, b in zip(errs[1], errs[2], strict=True))
        cells = [f"{e[0]:+.2%} / {e[1]:+.2%}" for e in (*errs, ext)]
        out.append(f"| {sigma:.3g} | {lin['thrust']:.3e} | " + " | ".join(cells) + " |")
        print(out[-1], flush=True)
    p_lin = p_limit(Spec.model_validate({}))
    out += [
        "",
        f"Free swimmer, no drag, A* = 0.01 (default mass): linear theory's p = {p_lin:.5f}.",
        "",
        "| panels, steps per period | St/A* | against p |",
        "|---|---|---|",
    ]
    sts = []
    for n, spp in ((20, 40), (40, 80), (80, 160)):
        r = run(
            Spec.model_validate(
                {
                    "gait": {"amplitude": 0.01},
                    "numerics": {"panels": n, "steps_per_period": spp, "tolerance": 1e-4},
                }
            )
        )
        sts.append(r["St"] / 0.01)
        out.append(f"| {n}, T/{spp} | {sts[-1]:.5f} | {sts[-1] / p_lin - 1:+.2%} |")
        print(out[-1], flush=True)
    ext = 2 * sts[2] - sts[1]
    out.append(f"| first-order extrapolation 2 x (80) - (40) | {ext:.5f} | {ext / p_lin - 1:+.2%} |")
    out += [
        "",
        "Mass ratio (default numerics, Newton on the centre of mass): St at M/(rho L^2) = 0.1, 0.0125 and",
        "0.01, and the change from 0.1 to 0.01 against linear theory's (the lateral recoil ~ 1/(M + m_a)):",
        "",
        "| case | 0.1 | 0.0125 | 0.01 | change 0.1 -> 0.01 | linear theory's change |",
        "|---|---|---|---|---|---|",
    ]
    for a, cp in ((0.05, 0.0), (0.2, 0.01)):
        st, lin = [], []
        for m in (100.0, 12.5, 10.0):
            data = {"gait": {"amplitude": a}, "body": {"mass": m}, "drag": {"cp": cp}}
            st.append(run(Spec.model_validate(data))["St"])
            lin.append(linear_result(Spec.model_validate(data | {"numerics": {"method": "linear"}}))["St"])
        out.append(
            f"| A* = {a}, C_P = {cp} | {st[0]:.5f} | {st[1]:.5f} | {st[2]:.5f} | {st[0] / st[2] - 1:+.2%} "
            f"| {lin[0] / lin[2] - 1:+.2%} |"
        )
        print(out[-1], flush=True)
    return out


def machine() -> str:
    from mdsection import cpu_model

    cpu = cpu_model()
    return (
        f"{cpu}, {os.cpu_count()} cores; Linux {platform.release()}; Python {platform.python_version()}, "
        f"numpy {np.__version__}, numba {numba.__version__}"
    )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", type=Path, default=Path("docs/BENCHMARKS.md"))
    p.add_argument(
        "--model-only",
        action="store_true",
        help="measure only the model's sections and replace them in --out (the rest is kept)",
    )
    args = p.parse_args()
    t_start = time.perf_counter()
    if args.model_only:
        from mdsection import replace_section, sections

        for heading, body in sections("\n".join(model_sections())).items():
            replace_section(args.out, heading, body.split("\n") + [""])
        print(f"updated the model's sections of {args.out}")
        return 0
    lines = [
        "# Benchmarks",
        "",
        f"Produced by `make bench` (`python bench/run.py --out {args.out}`) on "
        f"{dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC.",
        f"Machine: {machine()}.",
        "Timings are medians in one process after JIT compilation, single-threaded.",
        "",
        *model_sections(),
    ]
    from service_load import service_section

    lines += ["", *service_section()]
    print("\n".join(lines[-6:]), flush=True)
    from numerics_study import section as numerics_section

    lines += ["", *numerics_section()]
    lines += ["", f"Whole report: {time.perf_counter() - t_start:.0f} s.", ""]
    # Sections other scripts own (the FMU, the scale model, the scale-out run) are kept as they are.
    from mdsection import foreign_sections

    kept = foreign_sections(args.out, lines)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines + [s + "\n" for s in kept]))
    print(f"wrote {args.out}")
    return 0


def model_sections() -> list[str]:
    """The sections that measure the model (its kernels, a default case, the resolution study, the
    linear limit), each headed by its commit and machine: what a change of the model moves."""
    from flexswim.fmu import __version__
    from mdsection import git_commit

    lines = [
        "## Hydrodynamic core",
        "",
        f"`python bench/run.py --model-only --out docs/BENCHMARKS.md`, "
        f"{dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC, commit {git_commit()}, model {__version__}; "
        f"{machine()}.",
        "",
        "| quantity | value | target |",
        "|---|---|---|",
    ]
    for n in (500, 2000, 8000):
        rate = kernel_throughput(n)
        lines.append(f"| Biot-Savart kernel, {n} x {n} desingularised pairs | {rate:.2e} pairs/s | >= 1e9 |")
        print(lines[-1], flush=True)
    t100 = towed_100_periods()
    lines.append(f"| towed wave swimmer at the defaults (U = 1 m/s), 100 periods | {t100:.2f} s | <= 2 s |")
    print(lines[-1], flush=True)
    cold, warm = jit_times()
    lines.append(f"| JIT compilation + first steps, fresh process, empty numba cache | {cold:.1f} s | |")
    lines.append(f"| the same with the numba cache warm (cache=True) | {warm:.1f} s | |")

    lines += ["", "## One free-swimming case to steady state", ""]
    lines.append("A* = 0.2, C_P = 0.01, M = 100 kg/m, L = 1 m, f = 1 Hz, default numerics.")
    lines.append("")
    t_case, res = median_time(lambda: free_case(), 3)
    ref = free_case(numerics__steps_per_period=160, numerics__wake_cutoff=40.0, numerics__tolerance=1e-5)
    err = abs(res["St"] / ref["St"] - 1)
    lines += [
        "| quantity | value | target |",
        "|---|---|---|",
        f"| wall time to steady state (median of 3) | {t_case:.2f} s ({res['periods']} periods) | <= 5 s "
        "(stretch 1 s) |",
        f"| St at the defaults | {res['St']:.5f} | |",
        f"| converged reference (T/160, cutoff 40 L, tolerance 1e-5; 20 panels) | {ref['St']:.5f} | |",
        f"| difference | {err:.2%} | < 1 % |",
    ]
    print("\n".join(lines[-4:]), flush=True)

    lines += [
        "",
        "## Resolution study (free swimmer at the schema defaults: A* = 0.2, C_P = 0, M = 100 kg/m)",
        "",
        "| numerics | St | change from the defaults | periods |",
        "|---|---|---|---|",
    ]
    base = defaults_case()
    lines.append(f"| defaults (20 panels, T/40, cutoff 10 L) | {base['St']:.5f} | | {base['periods']} |")
    for label, kw in [
        ("steps_per_period 80", {"steps_per_period": 80}),
        ("wake_cutoff 20", {"wake_cutoff": 20.0}),
        ("panels 10", {"panels": 10}),
        ("panels 40", {"panels": 40}),
        ("panels 80", {"panels": 80}),
    ]:
        r = defaults_case(**kw)
        lines.append(f"| {label} | {r['St']:.5f} | {r['St'] / base['St'] - 1:+.2%} | {r['periods']} |")
        print(lines[-1], flush=True)
    r = run(Spec.model_validate({"body": {"com": "midpoint"}}))
    lines.append(
        f"| com = midpoint (not numerics: Newton on the spine point s = L/2, a comparison) | {r['St']:.5f} | "
        f"{r['St'] / base['St'] - 1:+.2%} | {r['periods']} |"
    )
    lines += ["", *linear_theory_section()]
    print("\n".join(lines[-12:]), flush=True)
    return lines


if __name__ == "__main__":
    sys.exit(main())
