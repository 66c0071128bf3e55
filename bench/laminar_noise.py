"""Why the slowest laminar swimmers never converge: their period means against the near-body treatment
of the wake (docs/REPRODUCTION.md, "The cases that do not converge").

    python bench/laminar_noise.py          # about 3 minutes on one core; not part of `make bench`

One case of the skin-friction preset with the paper's scheme (A* = 0.025, alpha = 8, Sw = 1000: U ~
0.03 f L, "stationary but noisy" as the preset ran it at model 0.3.1; at 0.3.2, without a fast start
and with the growing window, it converges after 50 periods), run to steady state as the preset does, with:

- the preset's numerics (the body feels the free wake with the exact point-vortex kernel);
- the body feeling the free wake through the wake's own Krasny core (as the wake feels the body);
- a solid-body (Rankine) cap of radius h/4, or of the core radius, on the exact kernel at the body;
- half and twice the vortex core; twice the steps per period.

The variants other than the numerics' own are experiments (monkeypatched here, not options of the
model). For each: St, converged, periods, the coefficient of variation of the last 40 period means of
U (their standard deviation over their mean) and their lag-one autocorrelation; for the first, the
distance of the nearest free vortex (the three newest excepted) to a body node, in core radii.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from flexswim.fmu.model import panel, steady
from flexswim.fmu.model.vortex import add_capped_velocity, add_induced_velocity
from flexswim.fmu.studies.presets import merge_spec, preset_cases

ROOT = Path(__file__).resolve().parents[1]


def case():
    scheme = json.loads((ROOT / "docs" / "paper-scheme.json").read_text())
    cases = merge_spec(preset_cases("skin-friction"), scheme)
    return next(
        s
        for _, s in cases
        if abs(s.gait.amplitude / s.body.length - 0.025) < 1e-12
        and s.drag.alpha == 8.0
        and abs(s.gait.frequency / 0.9947 - 1) < 1e-3
    )


def at_body(kernel):
    """panel.add_induced_velocity with its exact-kernel calls (delta^2 = 0: the body feeling the free
    wake in panel.VortexFlow._wake_at_body, its only such calls) made by ``kernel(px, py, x, y, g, u,
    v)`` instead."""

    def dispatch(px, py, x, y, g, delta2, u, v):
        if delta2 == 0.0:
            kernel(px, py, x, y, g, u, v)
        else:
            EXACT(px, py, x, y, g, delta2, u, v)

    return dispatch


EXACT = add_induced_velocity


def krasny(delta2):
    return lambda px, py, x, y, g, u, v: EXACT(px, py, x, y, g, delta2, u, v)


def capped(radius):
    return lambda px, py, x, y, g, u, v: add_capped_velocity(px, py, x, y, g, radius**2, u, v)


def run(spec, distances: list | None = None) -> dict:
    n = spec.numerics.steps_per_period
    core = spec.numerics.vortex_core * spec.body.length

    def observe(sim):
        w, b = sim.flow.wake, sim.flow.committed_body
        f = w.free
        if f.stop - f.start > 5:
            dx = w.x[f][None, :-3] - b.x[:, None]
            dy = w.y[f][None, :-3] - b.y[:, None]
            distances.append(float(np.sqrt(dx * dx + dy * dy).min()) / core)

    r = steady.run(spec, keep_simulation=True, observe=observe if distances is not None else None)
    U = r.simulation.record("U")
    means = np.array([U[1 + i * n : 1 + (i + 1) * n].mean() for i in range((U.size - 1) // n)])[-40:]
    lag1 = float(np.corrcoef(means[:-1], means[1:])[0, 1])
    cv = means.std(ddof=1) / abs(means.mean())
    return {"St": round(r.St, 4), "converged": r.converged, "periods": r.periods, "cv": f"{cv:.2%}",
            "lag-one autocorrelation": round(lag1, 2)}  # fmt: skip


def main() -> None:
    spec = case()
    distances: list[float] = []
    h = spec.body.length / spec.numerics.panels
    core = spec.numerics.vortex_core * spec.body.length
    variants = [
        ("the preset's numerics (exact kernel at the body)", None, {}),
        ("the free wake felt at the body through its Krasny core", krasny(core**2), {}),
        ("a Rankine cap of h/4 at the body", capped(0.25 * h), {}),
        ("a Rankine cap of the core radius at the body", capped(core), {}),
        ("half the vortex core", None, {"vortex_core": 0.01}),
        ("twice the vortex core", None, {"vortex_core": 0.04}),
        ("twice the steps per period", None, {"steps_per_period": 80}),
    ]
    for label, kernel, numerics in variants:
        panel.add_induced_velocity = EXACT if kernel is None else at_body(kernel)
        one = merge_spec([(None, spec)], {"numerics": numerics})[0][1] if numerics else spec
        row = run(one, distances if not distances and kernel is None and not numerics else None)
        print(json.dumps({"variant": label, **row}), flush=True)
    panel.add_induced_velocity = EXACT
    d = np.array(distances[-40 * spec.numerics.steps_per_period :])
    nearest = {
        "median": round(float(np.median(d)), 3),
        "share of steps below 0.5": round(float(np.mean(d < 0.5)), 3),
        "share below 0.1": round(float(np.mean(d < 0.1)), 4),
    }
    print(json.dumps({"nearest free vortex to a body node, last 40 periods, core radii": nearest}))


if __name__ == "__main__":
    sys.exit(main())
