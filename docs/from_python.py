"""flexswim from Python: one simulation, its time series and figure, linear theory, a small sweep and its
fit, and an FMU. Run it once flexswim is installed (the test suite runs it, tests/test_api.py):

    python docs/from_python.py [OUTPUT_FOLDER]

The numerics are coarse (10 elements, 20 steps per period, a short wake) so that it runs in seconds:
leave those options out for the defaults (20 elements, T/40), which are within 0.1 % of the converged
St at A* = 0.2.
"""

import sys
from pathlib import Path

import flexswim


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "flexswim-example")
    out.mkdir(parents=True, exist_ok=True)
    coarse = {"panels": 10, "steps_per_period": 20, "wake_cutoff": 3.0, "tolerance": 1e-2}
    print("flexswim", flexswim.__version__)

    # One free swimmer: the paper's wave at A* = 0.2 with a pressure drag C_P = 0.01 (options are named as
    # the CLI's: --steps-per-period is steps_per_period).
    r = flexswim.simulate(amplitude=0.2, cp=0.01, **coarse)
    print(f"St = {r.St:.4f}, Re = {r.Re:.3g}, U = {r.U:.4f} {r.units['U']}, converged: {r.converged}")

    # Its time series (a pandas DataFrame, one row per solver step) and its figure.
    ts = r.timeseries
    last = ts[ts.t > ts.t.iloc[-1] - 1.0 / r.spec["gait"]["frequency"]]  # the last beat period
    print(f"{len(ts)} steps; mean U over the last period {last.U.mean():.4f} m/s")
    r.plot(out / "run.png")

    # A spec as a dict (a partial spec, as a spec file holds), here answered by linear theory.
    lin = flexswim.simulate({"gait": {"amplitude": 0.02}, "numerics": {"method": "linear"}})
    print(f"linear theory at A* = 0.02: St/A* = {lin.St / lin.A_star:.4f}")

    # A sweep of three small-amplitude swimmers without parasitic drag: St = p A*.
    cases = [{"gait": {"amplitude": a}, "numerics": coarse} for a in (0.04, 0.06, 0.08)]
    s = flexswim.sweep(cases, workers=1)
    print(s.cases[["A_star", "St", "converged"]].to_string(index=False))
    p = s.fit["p"]
    print(f"p = {p['value']:.4f} +- {p['stderr']:.4f} from {p['n']} cases")
    s.write(out / "sweep")

    # The co-simulation FMU.
    fmu = flexswim.build_fmu(out / "Swimmer.fmu")
    print(f"{fmu.name}: {fmu.stat().st_size // 1024} kB")


# The guard matters: flexswim.sweep starts Dask worker processes, which import this file again.
if __name__ == "__main__":
    main()
