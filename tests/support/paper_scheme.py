"""The paper's scheme (docs/paper-scheme.json: the node lattice with point shedding, 20 panels, T/40)
on a few cases of the quick paper preset: the recorded numbers of tests/fmu/studies/test_paper_scheme.py.

First recorded before the quarter lattice became the default (model 0.2.0), so that the test showed
the paper's scheme kept its numbers through that change; recorded again at model 0.3.2 (commit in the
file), whose fast start no longer waits for the wake's cutoff: at the quick preset's tolerance of
1e-2 that moved St by -0.01 to +1.37 % (A* = 0.02, where the approach is slowest; its limit, at
tolerance 1e-5 after 167 periods, is 0.019119: 2.4 % below the old record and 3.8 % below the new,
both quick). Record again only for a change meant to move them:

    .venv/bin/python tests/support/paper_scheme.py --record
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECORD = Path(__file__).with_name("paper_scheme_cases.json")
# (study, amplitude, cp) of the quick paper preset: the vortex-drag cases (the fit of p) and two of
# the pressure-drag ones.
PICKED = [("vortex-drag", a, 0.0) for a in (0.02, 0.05, 0.08, 0.2)] + [
    ("pressure-drag", 0.2, 0.003),
    ("pressure-drag", 0.2, 0.03),
]


def cases():
    from flexswim.fmu.studies import presets

    scheme = json.loads((ROOT / "docs" / "paper-scheme.json").read_text())
    allc = presets.merge_spec(presets.preset_cases("paper", quick=True), scheme)
    out = []
    for study, a, cp in PICKED:
        (case,) = [c for c in allc if c[0] == study and c[1].gait.amplitude == a and c[1].drag.cp == cp]
        out.append(case)
    # Recorded when every study froze its wake at 10 L; the pressure-drag preset freezes at 5 L since
    # (presets.PRESSURE_DRAG_WAKE_CUTOFF): its cases run here at the cutoff they were recorded with.
    return presets.merge_spec(out, {"numerics": {"wake_cutoff": 10.0}})


def compute() -> dict:
    from flexswim.fmu.studies.fits import fit_cases
    from flexswim.fmu.studies.sweep import assemble_cases, run_case

    picked = cases()
    docs = assemble_cases(picked, [run_case(spec).document() for _, spec in picked])
    fit = fit_cases(docs)
    return {
        "St": [d["St"] for d in docs],
        "U": [d["U"] for d in docs],
        "periods": [d["periods"] for d in docs],
        "p": fit["p"]["value"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--record", action="store_true")
    args = ap.parse_args()
    doc = compute()
    if args.record:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
        )
        sys.path.insert(0, str(ROOT / "tests"))  # run as a script: support/ is not a package on the path
        from support.reference import machine

        head = {"recorded_at": commit.stdout.strip(), "machine": machine()}
        RECORD.write_text(json.dumps({**head, **doc}, indent=1) + "\n")
        print(f"wrote {RECORD}")
    print(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
