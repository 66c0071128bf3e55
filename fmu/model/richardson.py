"""Richardson extrapolation in the number of body elements (``numerics.extrapolation = "richardson"``).

The quarter lattice converges at second order in 1/N in the linear limit (the heaving plate, the
towed wave at small amplitude), but at large amplitude every force it gives carries an error of
first order: a towed wave swimmer at A* = 0.2 has its lateral force, moment, power and thrust
converge at order 0.9-1.1 from 20 to 160 elements, and a free swimmer's St with them; a rigid flat
plate heaving at h0/c = 0.2 too (order 0.92), so it comes with the large motion, not with the body's
curvature (docs/MODEL.md, "The body lattice", has the measurements and what is known of the cause).
An error c h + O(h^2), h = L / N, is removed to second order by running the case at N and at 2N
elements and taking

    X = 2 X(2N) - X(N)

for each period mean X (U, thrust, drag, power, the lateral-speed amplitude; a towed run's lateral-force
amplitude and moment harmonic). St, Re, Sw and the coefficients follow from those means as for
any run (:meth:`.results.CaseResult.build`). Where the error is not of the form c h + O(h^2) the
route removes less: on that plate (order 0.92 from 40 to 320 elements) the extrapolations from 20
and 40 up to 160 and 320 elements span 0.013 % of the lift, where the lattice's own values span
0.34 %, but they converge at no clean order. Both runs use the spec's own time step (at T/40 the default
lattice's St is within 1e-6 of T/80: docs/BENCHMARKS.md). Measured on the free swimmer at A* = 0.2
(docs/BENCHMARKS.md, "Richardson extrapolation in N"): the plain lattice's St converges at order
0.8-0.9 (C_P = 0), the extrapolated St at order 2.4-2.8; with 20 and 40 elements it is 0.008 % from
the finest extrapolation at C_P = 0 (the 20-element lattice: 0.12 %), 0.05 % at C_P = 0.01 (0.08 %),
where 20 elements are not yet in the asymptotic range, and 0.006 % from 40 and 80 elements there.
The period means carry what the steady-state judge leaves of the approach (up to about
numerics.tolerance): ask a tolerance below the accuracy wanted (1e-5 or less, against the default
1e-3).

The result is that of the requested spec (``panels`` N, ``extrapolation`` "richardson"), with the
extra field ``extrapolation``: both lattices' St and U, the extrapolated St's correction to the finer
lattice's and ``error_estimate``, the size of that correction relative to the extrapolated St: the
first-order estimate of the finer lattice's error, and an estimate, not a bound, of the extrapolated
St's. Measured, the extrapolated St's error was 7 and 24 times below it at C_P = 0 (N = 20, 40) and
5 times below it at C_P = 0.01 with N = 40, but 2.7 times above it there with N = 20 (the
pre-asymptotic case above); a bound would need a third lattice. ``periods`` counts both runs'
periods, ``wall_time`` both runs. A run that is not converged, or has no forward speed, leaves nothing
to extrapolate: the result is then that run's, with the requested spec and its ``failure`` saying at
which lattice. With ``keep_simulation`` the result keeps the finer run's Simulation (figures and time
series show the 2N lattice); ``observe`` watches the finer run only.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable
from typing import Any

from .gaits import gait_from_spec
from .results import CaseResult
from .schema import Spec

Progress = Callable[[float, str], None]

# Each run's share of the progress: the coarse lattice costs about what the fine one does (the free
# wake's direct sum dominates a default run's steps: 1.0 and 1.1 s at 20 and 40 elements).
COARSE_SHARE = 0.5


def extrapolated(
    spec: Spec,
    run: Callable[..., CaseResult],
    progress: Progress | None,
    keep_simulation: bool = False,
    observe: Callable[[Any], None] | None = None,
    **options: Any,
) -> CaseResult:
    """The Richardson-extrapolated result of ``spec`` (module docstring). ``run`` is the steady-state
    runner (:func:`.steady.run`), ``options`` its accelerate, initial_speed and stop."""
    n = spec.numerics.panels
    coarse = run(
        _lattice(spec, n), progress=_share(progress, 0.0, COARSE_SHARE, f"{n} elements: "), **options
    )
    if not _usable(coarse):
        return _unextrapolated(spec, coarse, n)
    fine = run(
        _lattice(spec, 2 * n),
        progress=_share(progress, COARSE_SHARE, 1.0, f"{2 * n} elements: "),
        keep_simulation=keep_simulation,
        observe=observe,
        **options,
    )
    if not _usable(fine):
        return _unextrapolated(spec, fine, 2 * n, coarse.periods or 0)
    result = _combined(spec, coarse, fine)
    result._simulation = fine.simulation
    return result


def _lattice(spec: Spec, panels: int) -> Spec:
    """``spec`` at ``panels`` elements, not extrapolated."""
    return spec.with_numerics(panels=panels, extrapolation="none")


def _share(progress: Progress | None, lo: float, hi: float, label: str) -> Progress | None:
    """One run's progress as its share [lo, hi] of the route's (monotone if the run's is)."""
    if progress is None:
        return None
    return lambda fraction, message: progress(min(0.99, lo + (hi - lo) * fraction), label + message)


def _usable(result: CaseResult) -> bool:
    return bool(result.converged) and result.U is not None and result.U > 0 and result.St is not None


def _unextrapolated(spec: Spec, result: CaseResult, panels: int, earlier_periods: int = 0) -> CaseResult:
    """The run at ``panels`` elements that left nothing to extrapolate, as the requested spec's result."""
    n = spec.numerics.panels
    which = "coarser" if panels == n else "finer"
    why = result.failure or "no forward speed"
    note = {"method": "richardson", "panels": [n, 2 * n], "extrapolated": False}
    update = {
        "spec": spec.model_dump(mode="json"),
        "converged": False,
        "failure": f"not extrapolated: at {panels} elements (the Richardson route's {which} lattice): {why}",
        "periods": (result.periods or 0) + earlier_periods,
        "extrapolation": note,
    }
    out = result.model_copy(update=update)
    out._simulation = result.simulation
    return out


def _towed_loads(spec: Spec, r: CaseResult) -> tuple[float | None, complex | None]:
    """A towed result's lateral-force amplitude (N/m) and moment harmonic (N m/m) from its coefficients."""
    assert r.U is not None
    q = 0.5 * spec.fluid.density * r.U * r.U * spec.body.length
    lift = None if r.lift_coefficient_amplitude is None else r.lift_coefficient_amplitude * q
    moment = None
    if r.moment_coefficient_amplitude is not None and r.moment_coefficient_phase is not None:
        size = r.moment_coefficient_amplitude * q * spec.body.length
        moment = cmath.rect(size, math.radians(r.moment_coefficient_phase))
    return lift, moment


def _combined(spec: Spec, coarse: CaseResult, fine: CaseResult) -> CaseResult:
    """2 X(2N) - X(N) for every period mean, as the result of ``spec``."""

    def x(a: Any, b: Any) -> Any:  # a at N, b at 2N
        return None if a is None or b is None else 2 * b - a

    # The beat frequency and tail excursion both runs had (a steady run keeps its inputs), as
    # steady.summarise takes them: St, Re and Sw then follow from the means alone.
    amplitude = gait_from_spec(spec).tail_excursion()
    frequency = spec.gait.frequency
    means: dict[str, Any] = {
        k: x(getattr(coarse, k), getattr(fine, k)) for k in ("U", "thrust", "drag", "power")
    }
    if spec.motion.type == "towed":
        (lift_c, moment_c), (lift_f, moment_f) = _towed_loads(spec, coarse), _towed_loads(spec, fine)
        means.update(lift_amplitude=x(lift_c, lift_f), moment_harmonic=x(moment_c, moment_f))
    extras: dict[str, Any] = {
        "V_amplitude": x(getattr(coarse, "V_amplitude", None), getattr(fine, "V_amplitude", None)),
        "averaged_periods": fine.averaged_periods,
    }
    notes = [
        f"{r.spec['numerics']['panels']} elements: {_refinement(r)}" for r in (coarse, fine) if _refinement(r)
    ]
    if notes:
        extras["refinement"] = "; ".join(notes)
    residuals = [r.residual for r in (coarse, fine) if r.residual is not None]
    result = CaseResult.build(
        spec,
        frequency=frequency,
        amplitude=amplitude,
        periods=(coarse.periods or 0) + (fine.periods or 0),
        converged=True,
        residual=max(residuals) if residuals else None,
        **means,
        **extras,
    )
    assert result.St is not None and fine.St is not None  # both lattices converged, U > 0
    n = spec.numerics.panels
    note = {
        "method": "richardson",
        "panels": [n, 2 * n],
        "extrapolated": True,
        "St": [coarse.St, fine.St],
        "U": [coarse.U, fine.U],
        "St_correction": result.St - fine.St,
        "error_estimate": abs(result.St - fine.St) / result.St,
    }
    result = result.model_copy(update={"extrapolation": note})
    return result


def _refinement(r: CaseResult) -> str | None:
    """A run's refinement note (steady.run's extra field), if it was run again at a finer step."""
    return getattr(r, "refinement", None)
