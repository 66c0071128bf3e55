"""Speed control of the swimmer FMU: a PI law, in the harness's step loop, sets the beat frequency.

Co-simulation with fmpy's low-level FMU2Slave: every communication step the harness reads the
swimmer's position, forms the speed averaged over the last beat period (the instantaneous U
oscillates at twice the beat frequency), and sets ``frequency`` = f0 + kp e + ki integral(e), with
e = target - mean speed, clipped to [f_min, f_max] (no integration while clipped: anti-windup).

    python clients/examples/speed_controller.py --target 0.8 --plot speed_controller.png
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

# A light, draggy swimmer reaches its speed in a few beats; coarse numerics keep the demo quick.
DEMO_PARAMETERS = {"mass": 5.0, "panels": 10, "steps_per_period": 20}
DEMO_INPUTS = {"amplitude": 0.2, "frequency": 1.0, "cp": 0.05}


@dataclass(frozen=True)
class PI:
    """The controller: gains kp [Hz s/m] and ki [Hz/m] on the speed error, frequency limits [Hz]."""

    kp: float = 0.5
    ki: float = 1.0
    f_min: float = 0.2
    f_max: float = 5.0


def run(
    fmu_path: str | Path,
    target: float = 0.8,
    stop_time: float = 20.0,
    step: float = 0.25,
    controller: PI = PI(),  # noqa: B008 - a frozen dataclass: the default is never mutated
    parameters: dict | None = None,
) -> dict[str, np.ndarray]:
    """Run the controlled swimmer; returns arrays t [s], U, mean_U [m/s] and frequency [Hz].

    step: communication step [s]; the speed is averaged over the initial beat period 1 / f0,
    which must be a whole number of steps.
    """
    kp, ki, f_min, f_max = controller.kp, controller.ki, controller.f_min, controller.f_max
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(fmu_path))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="swimmer",
    )
    values = {**DEMO_PARAMETERS, **(parameters or {}), **DEMO_INPUTS}
    f0 = values["frequency"]
    window = round(1.0 / (f0 * step))
    if abs(window * step * f0 - 1.0) > 1e-9:
        raise ValueError(f"step = {step} s must divide the beat period {1 / f0} s")
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for name, value in values.items():
            if isinstance(value, int) and name in ("panels", "steps_per_period"):
                slave.setInteger([vr[name]], [value])
            else:
                slave.setReal([vr[name]], [float(value)])
        slave.exitInitializationMode()
        xs: deque[float] = deque([slave.getReal([vr["x"]])[0]], maxlen=window + 1)
        integral, f = 0.0, f0
        out = {"t": [0.0], "U": [slave.getReal([vr["U"]])[0]], "mean_U": [0.0], "frequency": [f]}
        t = 0.0
        for _ in range(round(stop_time / step)):
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            t += step
            x, U = slave.getReal([vr["x"], vr["U"]])
            xs.append(x)
            mean_U = (xs[-1] - xs[0]) / (step * (len(xs) - 1))
            e = target - mean_U
            unclipped = f0 + kp * e + ki * (integral + e * step)
            f = min(max(unclipped, f_min), f_max)
            if f == unclipped:
                integral += e * step
            slave.setReal([vr["frequency"]], [f])
            for key, value in (("t", t), ("U", U), ("mean_U", mean_U), ("frequency", f)):
                out[key].append(value)
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return {k: np.asarray(v) for k, v in out.items()}


def plot(result: dict[str, np.ndarray], target: float, path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_u, ax_f) = plt.subplots(2, 1, sharex=True, figsize=(7, 5), constrained_layout=True)
    ax_u.plot(result["t"], result["U"], lw=0.8, color="0.6", label="U")
    ax_u.plot(result["t"], result["mean_U"], lw=1.5, label="period-mean U")
    ax_u.axhline(target, ls="--", color="k", lw=1, label="target")
    ax_u.set_ylabel("speed [m/s]")
    ax_u.legend(loc="lower right")
    ax_f.plot(result["t"], result["frequency"], lw=1.5, color="C1")
    ax_f.set_ylabel("frequency [Hz]")
    ax_f.set_xlabel("t [s]")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fmu", type=Path, help="Swimmer.fmu (default: build one in a temporary folder)")
    p.add_argument("--target", type=float, default=0.8, help="target speed [m/s]")
    p.add_argument("--stop-time", type=float, default=20.0, help="[s]")
    p.add_argument("--plot", type=Path, default=Path("speed_controller.png"), help="output PNG")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmu_path = args.fmu
        if fmu_path is None:
            from flexswim.fmu.fmi.build import build_fmu

            fmu_path = build_fmu(tmp)
        result = run(fmu_path, target=args.target, stop_time=args.stop_time)
    plot(result, args.target, args.plot)
    print(
        f"final period-mean speed {result['mean_U'][-1]:.4g} m/s (target {args.target:g}); wrote {args.plot}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
