"""The commands that compute on this machine: simulate, sweep, fit, fmu build and serve.

Each ``cmd_*`` takes the parsed arguments and returns the exit code: 0 success, 1 a run that failed
or did not converge; bad input raises UsageError or pydantic's ValidationError (exit code 2, see
flexswim.clients.cli.main). Results go to stdout; progress and notes go to stderr.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
import warnings
from pathlib import Path
from typing import IO, Any

from flexswim.fmu.model.results import RESULT_FIELDS, TOWED_FIELDS, CaseResult
from flexswim.fmu.model.schema import one_line

from .errors import UsageError
from .interrupt import EXIT_INTERRUPTED, stop_requests
from .options import read_spec_file, spec_from_args

# The rows of the plain-output table: the result contract, the towed fields, the reason of a
# failed run and a note (each shown only when there is one). The spec is left out: --json prints it.
TABLE_FIELDS = tuple(f for f in (*RESULT_FIELDS, *TOWED_FIELDS, "failure", "note") if f != "spec")


def _unit(field: str) -> str:
    """The unit of a result field, from the '[unit]' that ends its description in the one result
    model (flexswim.fmu.model.results.CaseResult); '' for numbers without one (St, Re, counts)."""
    info = CaseResult.model_fields.get(field)
    m = re.search(r"\[([^\]]+)\]$", (info.description or "") if info else "")
    return m[1] if m else ""


TABLE_UNITS = {f: _unit(f) for f in TABLE_FIELDS}


class ProgressBar:
    """A one-line progress bar on a stream (stderr), shown only for runs longer than ``delay`` [s]."""

    def __init__(self, stream: IO[str] | None = None, delay: float = 1.0):
        self.stream = stream if stream is not None else sys.stderr
        self.delay, self.t0, self.shown = delay, time.monotonic(), False

    def __call__(self, fraction: float, message: str = "") -> None:
        """Show fraction (0..1) done, with a short message."""
        if time.monotonic() - self.t0 < self.delay:
            return
        self.shown = True
        n = int(30 * min(max(fraction, 0.0), 1.0))
        self.stream.write(f"\r[{'#' * n}{'.' * (30 - n)}] {100 * fraction:5.1f}% {message[:40]:40s}")
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line (if it was shown)."""
        if self.shown:
            self.stream.write("\n")


def print_table(result: dict) -> None:
    """A simulation result as 'name value [unit]' lines on stdout (TABLE_FIELDS that it has; the
    unit where the field is dimensional, as U [m/s], thrust and drag [N/m]; failure and note only
    when set)."""
    for k in TABLE_FIELDS:
        if k in result and not (k in ("failure", "note") and result[k] is None):
            v = result[k]
            text = _plain(v)
            unit = TABLE_UNITS[k] if v is not None else ""
            print(f"{k:28s} {text}{f' [{unit}]' if unit else ''}")
    if result.get("extrapolation"):
        print(f"{'extrapolation':28s} {_extrapolation_line(result['extrapolation'])}")


def _extrapolation_line(e: dict) -> str:
    """The Richardson route's note (steady.run's extra field ``extrapolation``) in words."""
    coarse, fine = e["panels"]
    if not e.get("extrapolated"):
        return f"none (Richardson from {coarse} and {fine} elements: a run did not converge)"
    st = ", ".join(_plain(x) for x in e["St"])
    return (
        f"Richardson from {coarse} and {fine} elements (St {st}): correction to St "
        f"{e['St_correction']:+.3g}, estimated error {e['error_estimate']:.2g} of St"
    )


def _plain(v: Any) -> str:
    """A value as a person reads it: numbers to 6 digits, yes/no for flags, "undefined" for a value
    that has none (St of a swimmer without speed), never a Python repr."""
    if v is None:
        return "undefined"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def dump_json(doc: Any) -> None:
    """doc as one JSON document (one line) on stdout; numpy arrays as lists, NaN refused."""
    sys.stdout.write(json.dumps(doc, allow_nan=False, default=_json_default) + "\n")


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def load_sweep_file(path: Path) -> list:
    """A sweep file's (study, Spec) cases; a bad file or a bad case is a UsageError naming the file
    (and the case by its index: flexswim.fmu.studies.presets.load_sweep_file)."""
    from flexswim.fmu.studies import presets

    try:
        return presets.load_sweep_file(path)
    # ValueError: not JSON, not UTF-8, not a sweep file's form, a case that is not a valid spec;
    # RecursionError: nested too deeply for the json module.
    except (OSError, ValueError, RecursionError) as exc:
        raise UsageError(f"{path}: {exc}") from exc


def _simulate_outputs(args: argparse.Namespace, spec) -> tuple[str | None, str | None]:
    """Check --plot and --timeseries before the run: their formats (by extension), that the panel
    method runs (linear theory has no transient to draw or record), that the files can be written
    and are not one file. Returns (figure format, time-series format); UsageError otherwise."""
    from flexswim.fmu.studies.plots import figure_format
    from flexswim.fmu.studies.timeseries import format_of

    from .outputs import check_distinct, check_output_file

    formats: list[str | None] = []
    checks = (("--plot", args.plot, figure_format), ("--timeseries", args.timeseries, format_of))
    for option, path, fmt_of in checks:
        if path is None:
            formats.append(None)
            continue
        try:
            formats.append(fmt_of(path))
        except ValueError as exc:
            raise UsageError(f"{option} {exc}") from exc
        if spec.numerics.method == "linear":
            raise UsageError(
                f"{option} needs the panel method: linear theory (--method linear) has no transient"
            )
        check_output_file(path, option)
    if args.animate is not None:
        from flexswim.fmu.studies.animation import animation_format

        try:
            animation_format(args.animate)
        except ValueError as exc:
            raise UsageError(f"--animate {exc}") from exc
        if spec.numerics.method == "linear":
            raise UsageError("--animate needs the panel method: linear theory (--method linear) has no wake")
        check_output_file(args.animate, "--animate")
    if args.frames_per_period is not None:
        if not 1 <= args.frames_per_period <= 100:
            raise UsageError(f"--frames-per-period {args.frames_per_period}: allowed 1 to 100")
        if args.animate is None and formats[1] != "hdf5":
            raise UsageError(
                "--frames-per-period keeps wake frames for --animate or an HDF5 --timeseries: "
                "give one of them"
            )
    check_distinct({"--plot": args.plot, "--timeseries": args.timeseries, "--animate": args.animate})
    return formats[0], formats[1]


def explain_tethered(result: dict) -> dict:
    """A tethered swimmer (towed at 0 m/s) has a mean thrust, not a speed: say so in the result.

    St is undefined (U = 0) and the runner's words for a statistically judged run ("stationary
    but noisy: the mean of the last N periods ...") do not say that the mean is the thrust [N/m].
    Adds ``note`` (what the result is) and, where the statistical judgement stopped the run,
    rewrites ``failure`` in those terms; the numbers are the runner's. Other results unchanged."""
    spec = result.get("spec") or {}
    motion = spec.get("motion") or {}
    if motion.get("type") != "towed" or motion.get("speed") != 0 or result.get("thrust") is None:
        return result
    n = result.get("averaged_periods") or 1
    thrust = result["thrust"]
    result["note"] = (
        f"tethered swimmer (towed at 0 m/s): the result is its mean thrust, {thrust:.4g} N/m over the "
        f"last {n} period{'s' if n > 1 else ''}; it has no speed, so St, Re and the force coefficients "
        "are undefined"
    )
    tol = (spec.get("numerics") or {}).get("tolerance")
    if not result.get("converged") and n > 1 and result.get("residual") is not None:
        result["failure"] = (
            f"tethered: the mean thrust {thrust:.4g} N/m over the last {n} periods has a standard error of "
            f"{result['residual']:.2%} of it, above the tolerance {tol:g}, without drift: no free stream "
            "carries its wake off (only its own jet does), so the wake stays near the body and the thrust "
            "keeps fluctuating from period to period; raise --tolerance to accept that scatter"
        )
    return result


def cmd_simulate(args: argparse.Namespace) -> int:
    """flexswim simulate: one case to steady state; exit 1 if it did not converge.

    --plot and --timeseries are checked before the run (format by extension, a writable folder,
    the panel method). The result is printed (JSON or table) even when writing them fails after
    the run: that is one line on stderr and exit code 1. The progress bar shows the runner's
    work-based estimate (flexswim.fmu.model.progress); the figure shades the accelerated start.
    Ctrl-C stops the run between two steps (.interrupt): the outputs of the periods run so far are
    written and the exit code is 130.
    """
    with stop_requests() as interrupt:  # Ctrl-C from here on: stop between steps, write, exit 130
        from flexswim.fmu.model.steady import run

        spec = spec_from_args(args)
        plot_fmt, series_fmt = _simulate_outputs(args, spec)
        bar = ProgressBar()
        keep = plot_fmt is not None or series_fmt is not None or args.animate is not None
        recorder = None
        if args.animate is not None or args.frames_per_period is not None:
            from flexswim.fmu.studies.animation import DEFAULT_FRAMES_PER_PERIOD, WakeRecorder

            recorder = WakeRecorder(args.frames_per_period or DEFAULT_FRAMES_PER_PERIOD)
        result = run(
            spec,
            progress=bar,
            accelerate=not args.cold_start,
            keep_simulation=keep,
            stop=interrupt.is_set,
            observe=recorder,
        )
        code = _write_simulation(args, spec, result, bar, plot_fmt, recorder)
    return EXIT_INTERRUPTED if getattr(result, "interrupted", False) else code


class _NotWritten(Exception):
    """An output simulate cannot write, with the reason."""


def _write_output(option: str, path, result: CaseResult, spec, plot_fmt, recorder=None) -> None:
    """Write simulate's --plot, --timeseries or --animate file of a run (its Simulation kept in the
    result; ``recorder``: the wake frames kept, for --animate and an HDF5 file's wake history)."""
    sim = result.simulation
    if option == "--plot":
        from flexswim.fmu.studies.plots import plot_run

        if getattr(sim, "t", None) == 0:  # no step was run: no body placed, no wake
            raise _NotWritten("the run was interrupted before its first step")
        plot_run(result, path, fmt=plot_fmt)
        print(f"flexswim: wrote {path}", file=sys.stderr)
        return
    if option == "--animate":
        from flexswim.fmu.studies.animation import write_animation

        n = write_animation(recorder, path, sim)
        print(f"flexswim: wrote {path} ({n} frames)", file=sys.stderr)
        return
    from flexswim.fmu.studies import timeseries

    series = timeseries.series_from_simulation(sim)
    timeseries.write_timeseries(path, series, spec, timeseries.wake_snapshot(sim))
    history = ""
    if recorder is not None and timeseries.format_of(path) == "hdf5":
        from flexswim.fmu.studies.animation import write_wake_history

        history = f", a wake history of {write_wake_history(path, recorder)} frames"
    print(f"flexswim: wrote {path} ({len(series['t'])} rows{history})", file=sys.stderr)


def _write_simulation(
    args: argparse.Namespace, spec, result: CaseResult, bar: ProgressBar, plot_fmt, recorder=None
) -> int:
    """simulate's outputs: the figure and the time series if asked for, then the result (JSON or
    table), then the errors; the exit code (1: not converged or an output not written)."""
    if not getattr(result, "interrupted", False):  # an interrupted run's bar stays where it was
        bar(1.0, f"{'steady' if result.converged else 'stopped'} after {result.periods} periods")
    bar.close()
    outputs = (("--plot", args.plot), ("--timeseries", args.timeseries), ("--animate", args.animate))
    asked = [(option, path) for option, path in outputs if path is not None]
    errors = []
    sim = result.simulation
    for option, path in asked:
        try:
            if sim is None:  # answered without a run (a free swimmer that does not beat)
                raise _NotWritten(result.note)
            _write_output(option, path, result, spec, plot_fmt, recorder)
        except Exception as exc:  # whatever goes wrong with a file, the result is printed
            errors.append(f"cannot write {option} {path}: {exc or type(exc).__name__}")
    doc = explain_tethered(result.document())
    if args.json:
        dump_json(doc)
    else:
        print_table(doc)
    for error in errors:
        print(f"flexswim: error: {one_line(error)}", file=sys.stderr)
    return 0 if result.converged and not errors else 1


def cmd_sweep(args: argparse.Namespace) -> int:
    """flexswim sweep: run a preset or a sweep file, fit, write results.json, cases.csv, figures."""
    from flexswim.fmu.studies import fits, presets, sweep

    source = args.preset
    if source in presets.PRESETS:
        cases = presets.preset_cases(source, quick=args.quick)
    else:
        path = Path(source)
        if not path.is_file():
            raise UsageError(f"{source!r} is neither a preset ({', '.join(presets.PRESETS)}) nor a file")
        cases = load_sweep_file(path)
    if args.spec is not None:
        cases = presets.merge_spec(cases, read_spec_file(args.spec))
    cluster = cluster_from_args(args)
    if args.scheduler_file is not None and not args.scheduler_file.is_file():
        raise UsageError(f"--scheduler-file {args.scheduler_file}: no such file (start the scheduler first)")
    out = args.out or Path(f"results/{Path(source).stem}{'-quick' if args.quick else ''}")
    # Before any case runs: a folder that cannot be made or written would lose the whole sweep.
    from .outputs import check_output_dir

    check_output_dir(out, "--out")
    check_output_dir(args.cache or out / "cache", "--cache" if args.cache else "--out (its cache)")
    bar = ProgressBar(delay=0.0)
    print(f"flexswim: {len(cases)} cases -> {out}", file=sys.stderr)
    doc = sweep.run_sweep(
        cases,
        cache_dir=args.cache or out / "cache",
        scheduler=args.scheduler,
        workers=args.workers,
        progress=lambda done, total, msg: bar(done / total, f"{done}/{total} cases"),
        scheduler_file=args.scheduler_file,
        cluster=cluster,
    )
    bar.close()
    paths = sweep.write_outputs(doc, out)
    prov = doc["provenance"]
    print(fits.fit_table(doc["fit"]))
    failed = sum(1 for c in doc["cases"] if not c.get("converged"))
    print(
        f"flexswim: {len(doc['cases'])} cases ({prov['computed']} computed, {prov['cached']} cached, "
        f"{failed} not converged) in {prov['wall_time']:.1f} s; wrote {len(paths)} files to {out}",
        file=sys.stderr,
    )
    return 0


def cluster_from_args(args: argparse.Namespace):
    """The ClusterConfig of --cluster and its --cluster-option items (None without --cluster); a bad
    option, or dask-jobqueue missing, is a UsageError."""
    from flexswim.fmu.studies.cluster import ClusterOptionError, parse_cluster_options

    if args.cluster is None:
        if args.cluster_option:
            raise UsageError(f"--cluster-option {args.cluster_option[0]!r} needs --cluster slurm|pbs")
        return None
    try:
        config = parse_cluster_options(args.cluster, args.cluster_option)
        config.job_script()  # builds the script now: a missing 'hpc' extra is found before any run
    except ClusterOptionError as exc:
        raise UsageError(str(exc)) from exc
    return config


def cmd_fit(args: argparse.Namespace) -> int:
    """flexswim fit: refit the cases stored in a sweep's results.json (--write stores the fit)."""
    from flexswim.fmu.studies import fits

    try:
        doc = json.loads(Path(args.results).read_text())
        cases = doc["cases"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise UsageError(f"{args.results}: not a sweep results file ({exc})") from exc
    doc["fit"] = fits.fit_cases(cases)
    if args.json:
        sys.stdout.write(json.dumps(doc["fit"], allow_nan=False) + "\n")
    else:
        print(fits.fit_table(doc["fit"]))
    if args.write:
        Path(args.results).write_text(json.dumps(doc, indent=1, allow_nan=False))
    return 0


def cmd_fmu_build(args: argparse.Namespace) -> int:
    """flexswim fmu build [--fmi 2|3]: write the co-simulation FMU (needs the 'fmu' extra)."""
    if args.output.suffix != ".fmu":
        raise UsageError(f"--output {args.output}: an FMU file name must end in .fmu")
    try:
        from flexswim.fmu.fmi.build import build_fmu

        with warnings.catch_warnings(record=True) as caught:  # a build warning is one plain line
            warnings.simplefilter("always")
            path = build_fmu(args.output, fmi=args.fmi)
    except ImportError as exc:  # pythonfmu / pythonfmu3 are optional dependencies
        raise UsageError(f"building an FMU needs the 'fmu' extra (pip install flexswim[fmu]): {exc}") from exc
    for w in caught:
        print(f"flexswim: warning: {w.message}", file=sys.stderr)
    print(f"flexswim: wrote {path}", file=sys.stderr)
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    """flexswim serve: the REST service (needs the 'service' extra), its job runner a child process
    unless --runner inline. The checks before serving are the service's (flexswim.service.serve): a
    refusal is a UsageError of its one line."""
    try:
        from flexswim.service.serve import ServeError, prepare, serve, settings_from
    except ImportError as exc:  # fastapi, uvicorn and distributed are an optional dependency
        raise UsageError(f"serving needs the 'service' extra (pip install flexswim[service]): {exc}") from exc
    given = {
        k: getattr(args, k)
        for k in ("host", "port", "db", "workers", "runner", "scheduler", "scheduler_file")
    }
    try:
        settings = settings_from(given)
        sock = prepare(settings)
    except ServeError as exc:
        raise UsageError(str(exc)) from exc
    serve(settings, sock)
    return 0
