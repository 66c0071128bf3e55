"""An estimate of what a case costs, to run a sweep's longest cases first (so that one slow case does
not finish the sweep alone, with every other worker idle).

The estimate is a relative measure, not seconds: a steady-state run takes about as many periods as its
wake needs to reach ``numerics.wake_cutoff`` (progress.wake_periods, with linear theory's speed for a
free swimmer; ``max_periods`` where that is unknown, as for a tethered swimmer, or beyond it), and
each step costs the lattice's solve (panels^2) plus the free wake's direct Biot-Savart sum over the
vortices shed so far (about one per step): steps * panels^2 + steps^3 / 3 for ``steps`` = periods *
steps_per_period, summed over the lattices at panels and 2 x panels for the Richardson route
(``numerics.extrapolation``). The linear method costs nothing by this measure.
"""

from __future__ import annotations

from flexswim.fmu.model.judge import MIN_PERIODS
from flexswim.fmu.model.progress import wake_periods
from flexswim.fmu.model.schema import Spec


def estimated_cost(spec: Spec) -> float:
    """The relative cost of running ``spec`` to steady state (module docstring)."""
    num = spec.numerics
    if num.method == "linear":
        return 0.0
    if num.max_periods <= MIN_PERIODS:  # the wake's periods cannot change it: no linear theory (ms)
        periods: float = num.max_periods
    else:
        wake = wake_periods(spec)
        periods = num.max_periods if wake is None else min(max(wake, MIN_PERIODS), num.max_periods)
    steps = periods * num.steps_per_period
    lattices = (num.panels, 2 * num.panels) if num.extrapolation == "richardson" else (num.panels,)
    return sum(steps * n**2 + steps**3 / 3.0 for n in lattices)


def longest_first(specs: dict[str, Spec]) -> list[str]:
    """The keys of ``specs`` ordered by estimated cost, the costliest first (ties keep their order)."""
    cost = {k: estimated_cost(s) for k, s in specs.items()}
    return sorted(specs, key=lambda k: -cost[k])
