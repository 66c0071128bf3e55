"""FMU step times in fresh host processes: the first doStep cold and warm, and the later steps.

Builds the FMI 2.0 Swimmer.fmu, then runs it in a manual fmpy FMU2Slave loop, each run in a new
Python process (as a co-simulation host would): schema defaults (20 panels, 40 steps per period),
h = 1/64 s, 60 s of simulated time (3840 doSteps). The first doStep is timed alone; the others give
the median, p99 and the largest step. The runs, in order: the model-core copy turned off
(FLEXSWIM_FMU_STABLE_COPY=0: numba compiles in every process), then the default (the copy in a new,
empty cache folder: the first ever run on a machine), then twice more with that cache warm.

    python bench/fmu_steps.py --update docs/BENCHMARKS.md
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import textwrap
from datetime import date
from pathlib import Path

from mdsection import cpu_model, section_main

HEADING = "## FMU"
STOP, H = 60.0, 1.0 / 64.0

HOST = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path, stop, h = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="Swimmer", instanceName="s")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    n = int(round(stop / h))
    times = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fmu.doStep(currentCommunicationPoint=i * h, communicationStepSize=h)
        times[i] = time.perf_counter() - t0
    U = fmu.getReal([vr["U_mean"]])[0]
    fmu.terminate()
    fmu.freeInstance()
    later = times[1:]
    k = int(np.argmax(later))
    print(json.dumps({
        "first": float(times[0]), "median": float(np.median(later)),
        "p99": float(np.percentile(later, 99)), "max": float(later[k]), "max_at": (k + 2) * h,
        "over20": int(np.sum(later > 20 * np.median(later))), "U_mean": U,
    }))
    """
)


def run_host(fmu: Path, env: dict[str, str]) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", HOST, str(fmu), str(STOP), str(H)],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        timeout=900,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"host exited {done.returncode}: {done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def make() -> list[str]:
    from flexswim.fmu.fmi.build import build_fmu

    work = Path(tempfile.mkdtemp(prefix="flexswim-fmu-bench-"))
    fmu = build_fmu(work / "Swimmer.fmu")
    cache = {"FLEXSWIM_CACHE_DIR": str(work / "cache")}  # empty: the first ever run on a machine
    runs = [
        ("copy off (`FLEXSWIM_FMU_STABLE_COPY=0`)", "never hits", {"FLEXSWIM_FMU_STABLE_COPY": "0"}),
        ("default: stable copy, first ever run", "cold", cache),
        ("default, next process", "warm", cache),
        ("default, next process", "warm", cache),
    ]
    rows = []
    for label, state, env in runs:
        r = run_host(fmu, env)
        print(f"{label}: {r}", file=sys.stderr, flush=True)
        ms = {k: r[k] * 1e3 for k in ("median", "p99", "max")}
        rows.append(
            f"| {label} | {state} | {r['first']:.2f} s | {ms['median']:.2f} ms | {ms['p99']:.1f} ms "
            f"| {ms['max']:.0f} ms ({r['max_at']:.1f} s) | {ms['max'] / ms['median']:.0f}x | {r['over20']} |"
        )
    cpu = cpu_model()
    import fmpy
    import numba
    import pythonfmu

    return [
        HEADING,
        "",
        f"`python bench/fmu_steps.py --update docs/BENCHMARKS.md`, {date.today().isoformat()}, {cpu}, "
        f"{os.cpu_count()} cores (shared), Python {platform.python_version()}, numba {numba.__version__}, "
        f"pythonfmu {pythonfmu.__version__}, fmpy {fmpy.__version__}.",
        "",
        "The FMI 2.0 `Swimmer.fmu` in a manual fmpy `FMU2Slave` loop, each run a fresh host process:",
        "schema defaults (20 panels, 40 steps per period, dt = 1/40 s), h = 1/64 s, 60 s of simulated",
        "time (3840 doSteps); the first doStep timed alone, the distribution over the 3839 others (one",
        "run each: the tails are noisy on shared cores).",
        "",
        "| model core loaded from | numba cache | first doStep | median | p99 | largest later step (at t) "
        "| largest / median | steps > 20x median |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "The largest later step, when it is large, is the first wake freeze (vortices beyond 10 body",
        "lengths, t = 13.3 s at the defaults): its kernels compile on first use unless cached.",
    ]


if __name__ == "__main__":
    sys.exit(section_main(__doc__, HEADING, make))
