"""The Python API: :func:`simulate`, :func:`sweep`, :func:`fit`, :func:`build_fmu` and their results.

They do what the CLI's commands do (``flexswim simulate``, ``sweep``, ``fit``, ``fmu build``) and
take the same options, as keyword arguments named as the CLI's options without their dashes
(``steps_per_period`` for ``--steps-per-period``). Decisions:

- A spec may be given as a :class:`~flexswim.fmu.model.schema.Spec`, a dict (a partial spec, as a
  spec file holds: every field left out takes its default) or the path of a JSON spec file (or of a
  result document, whose ``spec`` is used); keyword options override it. Bad input raises pydantic's
  ``ValidationError`` (naming the field, the value and the allowed range), an unknown keyword a
  ``TypeError`` listing the options, an option that does not fit the gait a ``ValueError``.
- Nothing is printed: ``progress`` takes a callable, called with (fraction done, message), or True
  for the CLI's progress bar on stderr.
- :func:`sweep` runs on an embedded Dask cluster of ``workers`` processes (default: one per core) or
  on the scheduler at ``scheduler``, like ``flexswim sweep``. Its cases are cached in ``cache`` (a
  folder; default: none, every case is computed). The embedded cluster's workers are processes that
  import the calling script again: a script that sweeps must keep its work under
  ``if __name__ == "__main__":``, as with Python's multiprocessing (a notebook needs nothing).
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from pydantic import PrivateAttr

from flexswim.fmu.model.results import CaseResult
from flexswim.fmu.model.schema import Spec

Progress = Callable[[float, str], None]

# The spec options that are not schema fields: the gait's type and a towed motion.
_EXTRA_OPTIONS = ("gait", "towed_speed")


def _options() -> dict[str, tuple[str, str]]:
    """{keyword: (section, field)} for every spec option (the CLI's, without dashes)."""
    from flexswim.clients.cli.options import spec_options

    return {opt[2:].replace("-", "_"): (section, name) for opt, (section, name, _f) in spec_options().items()}


def make_spec(spec: Spec | dict | str | Path | None = None, **options: Any) -> Spec:
    """The validated Spec of ``spec`` (a Spec, a partial spec as a dict, a JSON spec file's path or
    None for the defaults) with the keyword ``options`` set (see the module docstring)."""
    from flexswim.clients.cli.errors import UsageError
    from flexswim.clients.cli.options import apply_options, check_spec_keys, read_spec_file

    known = _options()
    unknown = sorted(set(options) - set(known) - set(_EXTRA_OPTIONS))
    if unknown:
        allowed = ", ".join(sorted((*known, *_EXTRA_OPTIONS)))
        raise TypeError(f"unexpected keyword argument {unknown[0]!r}; the spec options are: {allowed}")
    try:
        if isinstance(spec, Spec):
            data = spec.model_dump(mode="json")
        elif isinstance(spec, dict):
            data = check_spec_keys(json.loads(json.dumps(spec)), "spec")  # a copy: never changed
        elif isinstance(spec, (str, Path)):
            data = read_spec_file(Path(spec))
        elif spec is None:
            data = {}
        else:
            raise TypeError(f"spec: a Spec, a dict or a file's path, not {type(spec).__name__}")
        values = {name: v for name, v in options.items() if name not in _EXTRA_OPTIONS}
        return apply_options(data, values, options.get("gait"), options.get("towed_speed"))
    except UsageError as exc:
        raise ValueError(str(exc)) from None


def _progress(progress: Progress | bool | None) -> tuple[Progress | None, Callable[[], None]]:
    """(the callable to pass on, what to call at the end) for a ``progress`` argument."""
    if progress is True:
        from flexswim.clients.cli.local import ProgressBar

        bar = ProgressBar()
        return bar, bar.close
    return (progress or None), (lambda: None)


class Result(CaseResult):
    """The steady state of one simulation: the fields of
    :class:`flexswim.fmu.model.results.CaseResult` (St, Re, Sw, A_star, U [m/s], thrust and drag
    [N/m], power [W/m], power_coefficient, cost_of_transport [J/(kg m)], periods, converged,
    residual, spec, ...; towed runs their coefficients; ``units`` maps each to its unit), plus the
    run's time series, figure and (with the frames kept) animation. ``to_dict()`` is the JSON
    document (``flexswim simulate --json``)."""

    _recorder: Any = PrivateAttr(default=None)  # the wake frames simulate(frames_per_period=N) kept

    @property
    def units(self) -> dict[str, str]:
        """{field: unit} for the dimensional fields (from the fields' descriptions)."""
        from flexswim.clients.cli.local import TABLE_UNITS

        return {k: u for k, u in TABLE_UNITS.items() if u}

    def to_dict(self) -> dict:
        """The result's JSON document (what ``flexswim simulate --json`` prints)."""
        return self.document()

    def _kept(self) -> Any:
        sim = self.simulation
        if sim is None:
            method = self.spec.get("numerics", {}).get("method")
            why = "linear theory computes no time series" if method == "linear" else "no simulation was kept"
            raise ValueError(f"this result has no time series: {why}")
        return sim

    @property
    def timeseries(self) -> Any:
        """The run's time series as a pandas DataFrame: one row per solver step (and the initial
        state), the columns of ``flexswim simulate --timeseries`` (t [s], U, V [m/s], x, y [m],
        thrust, lateral_force, drag [N/m], power [W/m], moment [N.m/m]); ``.attrs`` holds ``units`` and
        ``spec``."""
        import pandas as pd

        from flexswim.fmu.studies.timeseries import SERIES_COLUMNS, series_from_simulation

        frame = pd.DataFrame(series_from_simulation(self._kept()))
        frame.attrs["units"] = {name: unit for name, unit, _ in SERIES_COLUMNS}
        frame.attrs["spec"] = self.spec
        return frame

    def animate(self, path: str | Path) -> Path:
        """The wake in motion (as ``simulate --animate``), written to ``path`` (.gif or .mp4), which is
        returned; needs the frames that ``simulate(..., frames_per_period=N)`` keeps."""
        from flexswim.fmu.studies.animation import write_animation

        sim = self._kept()
        recorder = self._recorder
        if recorder is None:
            raise ValueError("no wake frames were kept: run simulate(..., frames_per_period=4) to animate")
        write_animation(recorder, path, sim)
        return Path(path)

    def plot(self, path: str | Path | None = None, fmt: str | None = None) -> Any:
        """The run's figure (speed transient beside the last body and wake, as ``simulate --plot``):
        written to ``path`` (png, svg or pdf by its extension, or ``fmt``), which is returned; without
        a path, the PNG bytes (``IPython.display.Image(r.plot())`` shows them in a notebook)."""
        from flexswim.fmu.studies.plots import plot_run

        self._kept()
        return plot_run(self, path, fmt)


def _result(case: CaseResult) -> Result:  # the case's fields, its Simulation kept
    out = Result.model_validate(case.model_dump())
    out._simulation = case.simulation
    return out


def simulate(
    spec: Spec | dict | str | Path | None = None,
    /,
    *,
    progress: Progress | bool | None = None,
    frames_per_period: int | None = None,
    **options: Any,
) -> Result:
    """Run one simulation to its steady state, as ``flexswim simulate`` does.

    ``spec``: a Spec, a partial spec (dict), a JSON spec file's path, or None (the defaults: the
    paper's turbulent-regime swimmer); ``options``: the CLI's spec options as keywords (amplitude,
    frequency, cp, alpha, panels, steps_per_period, method, towed_speed, gait, ...), overriding
    ``spec``. A run that does not reach steady state within ``max_periods`` is returned with
    ``converged`` False and the reason in ``failure`` (as the CLI reports it, with exit code 1).
    ``frames_per_period``: keep that many wake frames per beat period, for :meth:`Result.animate`.
    """
    from flexswim.fmu.model.steady import run

    the_spec = make_spec(spec, **options)
    recorder = None
    if frames_per_period is not None:
        from flexswim.fmu.studies.animation import WakeRecorder

        recorder = WakeRecorder(frames_per_period)
    call, close = _progress(progress)
    try:
        result = _result(run(the_spec, progress=call, keep_simulation=True, observe=recorder))
    finally:
        close()
    result._recorder = recorder
    return result


class SweepResult:
    """A sweep's results: ``cases`` (a pandas DataFrame, one row per case: its study, A*, C_P, alpha
    and the result fields; ``documents`` keeps the JSON objects, spec included), ``fit`` (the
    scaling-law fits, each {"value", "stderr", "n", "range"}), ``provenance``; ``to_dict()`` is
    ``results.json``; ``write(folder)`` writes it with cases.csv and the figures, as ``flexswim sweep``."""

    def __init__(self, doc: dict):
        self._doc = doc

    @property
    def documents(self) -> list[dict]:
        return self._doc["cases"]

    @property
    def fit(self) -> dict:
        return self._doc["fit"]

    @property
    def provenance(self) -> dict:
        return self._doc.get("provenance", {})

    @property
    def cases(self) -> Any:
        import pandas as pd

        rows = []
        for case in self.documents:
            spec = case.get("spec", {})
            drag = spec.get("drag", {})
            row = {"cp": drag.get("cp"), "alpha": drag.get("alpha")}
            row.update({k: v for k, v in case.items() if k != "spec" and not isinstance(v, (dict, list))})
            rows.append(row)
        return pd.DataFrame(rows)

    def to_dict(self) -> dict:
        return self._doc

    def write(self, folder: str | Path, figures: bool = True) -> list[Path]:
        """results.json, cases.csv and (with ``figures``) the sweep's figures in ``folder``."""
        from flexswim.fmu.studies.sweep import write_outputs

        return write_outputs(self._doc, folder, figures=figures)

    def __repr__(self) -> str:
        done = sum(1 for c in self.documents if c.get("converged"))
        return f"<SweepResult: {len(self.documents)} cases, {done} converged>"


def _sweep_cases(source: Any, quick: bool) -> list:
    from flexswim.fmu.studies import presets

    if isinstance(source, str) and source in presets.PRESETS:
        return presets.preset_cases(source, quick=quick)
    if isinstance(source, (str, Path)):
        path = Path(source)
        if not path.is_file():
            raise ValueError(f"{source!r} is neither a preset ({', '.join(presets.PRESETS)}) nor a file")
        return presets.load_sweep_file(path)
    if isinstance(source, Iterable):
        return [(None, make_spec(s)) for s in source]
    raise TypeError(f"a preset's name, a sweep file's path or a list of specs, not {type(source).__name__}")


def sweep(
    preset_or_cases: str | Path | Iterable[Spec | dict],
    quick: bool = False,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    cache: str | Path | None = None,
    progress: Progress | bool | None = None,
) -> SweepResult:
    """Run a sweep and fit the scaling laws, as ``flexswim sweep`` does: ``preset_or_cases`` is a
    preset's name (vortex-drag, pressure-drag, skin-friction, paper), a sweep file's path or a list
    of specs (Spec or dict); ``quick`` the presets' coarse numerics (for trying things, not for
    numbers); ``workers`` the embedded cluster's processes (default: one per core) or ``scheduler``
    a Dask scheduler's address; ``cache`` a folder where cases are kept and found again."""
    from flexswim.fmu.studies.sweep import run_sweep

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers: a number of processes >= 1, not {workers!r}")
    cases = _sweep_cases(preset_or_cases, quick)
    if not cases:
        raise ValueError("the sweep has no cases")
    call, close = _progress(progress)
    step = (lambda done, total, msg: call(done / total, f"{done}/{total} cases")) if call else None
    try:
        with tempfile.TemporaryDirectory(prefix="flexswim-sweep-") as scratch:
            doc = run_sweep(cases, cache if cache is not None else scratch, scheduler, workers, step)
    finally:
        close()
    return SweepResult(doc)


def fit(cases: SweepResult | Iterable[dict] | str | Path) -> dict:
    """The scaling-law fits (p, k0, k1, k2, k3, the Re-Sw exponents, as ``flexswim fit``) of a
    sweep's cases: a SweepResult, its case documents, or a results.json's path."""
    from flexswim.fmu.studies.fits import fit_cases

    if isinstance(cases, SweepResult):
        docs = cases.documents
    elif isinstance(cases, (str, Path)):
        docs = json.loads(Path(cases).read_text())["cases"]
    else:
        docs = [c.to_dict() if isinstance(c, Result) else dict(c) for c in cases]
    return fit_cases(docs)


def build_fmu(path: str | Path, fmi: int = 2) -> Path:
    """Write the co-simulation FMU (model ``Swimmer``, FMI 2.0 or 3.0) to ``path``, as ``flexswim fmu
    build``; returns the path."""
    from flexswim.fmu.fmi.build import build_fmu as build

    if fmi not in (2, 3):
        raise ValueError(f"fmi: 2 or 3, not {fmi!r}")
    return Path(build(Path(path), fmi=fmi))
