"""St of the pressure-drag study's slowest cases at three wake cutoffs (the choice of
fmu/studies/presets.py's PRESSURE_DRAG_WAKE_CUTOFF; docs/BENCHMARKS.md, "Slow swimmers").

    python bench/wake_cutoff_study.py default     # the default model
    python bench/wake_cutoff_study.py paper       # the paper's scheme (docs/paper-scheme.json)

One JSON line per run: the case (A*, C_P), the cutoff (body lengths), St, periods, converged and the
wall time (s). About 2 and 3 minutes on one core. Not part of `make bench`.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from flexswim.fmu.model import steady
from flexswim.fmu.studies.presets import merge_spec, preset_cases

CASES = ((0.02, 0.1), (0.02, 0.03), (0.04, 0.1), (0.02, 0.01))  # the slowest, by their wall time
CUTOFFS = (2.5, 5.0, 10.0)


def main(model: str) -> None:
    cases = preset_cases("pressure-drag")
    if model == "paper":
        scheme = Path(__file__).resolve().parents[1] / "docs" / "paper-scheme.json"
        cases = merge_spec(cases, json.loads(scheme.read_text()))
    for a, cp in CASES:
        spec = next(s for _, s in cases if abs(s.gait.amplitude - a) < 1e-12 and abs(s.drag.cp - cp) < 1e-12)
        for cutoff in CUTOFFS:
            one = merge_spec([(None, spec)], {"numerics": {"wake_cutoff": cutoff}})[0][1]
            t = time.perf_counter()
            r = steady.run(one)
            row = {"model": model, "A*": a, "cp": cp, "cutoff": cutoff, "St": r.St, "periods": r.periods,
                   "converged": r.converged, "wall": round(time.perf_counter() - t, 1)}  # fmt: skip
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] not in ("default", "paper"):
        raise SystemExit("usage: python bench/wake_cutoff_study.py default|paper")
    main(sys.argv[1])
