"""The paper preset's wall time, one checkout against another, in one sitting.

    python bench/preset_time.py BEFORE=/path/to/old/checkout AFTER=/path/to/this/checkout

Each checkout needs its own installed virtual environment (`make install` there: .venv/bin/flexswim).
For the default model and for the paper's scheme (docs/paper-scheme.json of each checkout), runs
`flexswim sweep paper` uncached (a fresh output and cache folder each) with the embedded cluster, one
run after the other and the checkouts alternating, and prints a Markdown table: the command's wall
time, the cases' own wall times summed, the longest case, and the cases that did not converge. About
8 minutes for two checkouts on 2 cores; not part of `make bench`. Run it on an otherwise idle machine.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MODELS = (("default", ()), ("paper's scheme", ("--spec", "docs/paper-scheme.json")))


def sweep(checkout: Path, extra: tuple[str, ...], out: Path) -> dict:
    """One uncached `flexswim sweep paper` in ``checkout``: its wall time and its cases' summary."""
    t = time.perf_counter()
    cmd = [str(checkout / ".venv" / "bin" / "flexswim"), "sweep", "paper", *extra, "--out", str(out)]
    subprocess.run(cmd, cwd=checkout, check=True, capture_output=True)
    wall = time.perf_counter() - t
    doc = json.loads((out / "results.json").read_text())
    cases = [c.get("result", c) for c in doc.get("cases", doc)]
    longest = max(cases, key=lambda r: r["wall_time"] or 0.0)
    s = longest["spec"]
    a_star = s["gait"]["amplitude"] / s["body"]["length"]
    where = f"A* = {a_star:g}, C_P = {s['drag']['cp']:g}, alpha = {s['drag']['alpha']:g}"
    return {
        "wall": wall,
        "case_time": sum(r["wall_time"] or 0.0 for r in cases),
        "longest": f"{longest['wall_time']:.1f} s ({where}, Sw = {longest['Sw']:.3g})",
        "unconverged": sum(not r["converged"] for r in cases),
        "cases": len(cases),
    }


def main() -> None:
    pairs = [a.split("=", 1) for a in sys.argv[1:]]
    if not pairs or any(len(p) != 2 for p in pairs):
        sys.exit(__doc__)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for model, extra in MODELS:
            for label, path in pairs:
                out = Path(tmp) / f"{label}-{len(rows)}"
                r = sweep(Path(path).resolve(), extra, out)
                rows.append((label, model, r))
                print(f"{label}, {model}: {r['wall']:.0f} s", file=sys.stderr, flush=True)
    print("| checkout | model | wall | case time | longest case | not converged |")
    print("|---|---|---|---|---|---|")
    for label, model, r in rows:
        print(
            f"| {label} | {model} | {r['wall']:.0f} s | {r['case_time']:.0f} s | {r['longest']} | "
            f"{r['unconverged']} of {r['cases']} |"
        )


if __name__ == "__main__":
    main()
