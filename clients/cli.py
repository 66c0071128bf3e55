"""The ``flexswim`` command line. Spec options are generated from the one schema (fmu.schema).

Exit codes: 0 success, 1 a run that failed or did not converge, 2 bad input (one line on stderr).
With --json, stdout holds exactly one JSON document; progress and logs go to stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from fmu.schema import (
    Body,
    Drag,
    Fluid,
    HeavePitchGait,
    Numerics,
    Spec,
    WaveGait,
    format_validation_error,
)

# Option -> (section, field). Sections and fields are the schema's; the option is the field name
# with dashes. Fields shared by both gaits (frequency) map to the same option.
_SECTIONS: list[tuple[str, type[BaseModel]]] = [
    ("gait", WaveGait),
    ("gait", HeavePitchGait),
    ("body", Body),
    ("fluid", Fluid),
    ("drag", Drag),
    ("numerics", Numerics),
]


class UsageError(Exception):
    """Bad command-line input: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage too)
        raise UsageError(message)


def _describe(field) -> str:
    extra = field.json_schema_extra or {}
    unit = extra.get("unit")
    bounds = []
    for m in field.metadata:
        for name, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
            if getattr(m, name, None) is not None:
                bounds.append(f"{sym} {getattr(m, name)}")
    parts = [field.description or ""]
    if unit and unit != "1":
        parts.append(f"[{unit}]")
    if bounds:
        parts.append(f"({', '.join(bounds)})")
    parts.append(f"default {field.default}")
    return " ".join(p for p in parts if p)


def spec_options() -> dict[str, tuple[str, str, Any]]:
    """{option: (section, field, FieldInfo)} for every schema field that is a plain value."""
    out: dict[str, tuple[str, str, Any]] = {}
    for section, model in _SECTIONS:
        for name, field in model.model_fields.items():
            if name == "type":
                continue
            opt = "--" + name.replace("_", "-")
            out.setdefault(opt, (section, name, field))
    return out


def add_spec_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("simulation spec (SI units; defaults: the paper's turbulent setup)")
    g.add_argument("--spec", type=Path, help="JSON file with a (partial) spec; options override it")
    g.add_argument("--gait", choices=["wave", "heave_pitch"], help="gait type (default wave)")
    g.add_argument(
        "--towed-speed",
        type=float,
        metavar="U",
        help="tow at this speed [m/s] instead of swimming free",
    )
    for opt, (_section, name, field) in spec_options().items():
        ann = field.annotation
        if ann is bool:
            g.add_argument(opt, action=argparse.BooleanOptionalAction, default=None, help=_describe(field))
            continue
        typ = int if ann is int else (str if name == "com" else float)
        g.add_argument(opt, type=typ, default=None, metavar=name.upper(), help=_describe(field))


def spec_from_args(args: argparse.Namespace) -> Spec:
    """Merge --spec FILE and the options into one validated Spec (ValidationError if invalid)."""
    data: dict[str, Any] = {}
    if args.spec is not None:
        try:
            data = json.loads(args.spec.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UsageError(f"--spec {args.spec}: {exc}") from exc
        if not isinstance(data, dict):
            raise UsageError(f"--spec {args.spec}: expected a JSON object")
    if args.gait is not None:
        data.setdefault("gait", {})["type"] = args.gait
    if args.towed_speed is not None:
        data["motion"] = {"type": "towed", "speed": args.towed_speed}
    gait_type = data.get("gait", {}).get("type", "wave")
    gait_fields = (WaveGait if gait_type == "wave" else HeavePitchGait).model_fields
    for opt, (section, name, _field) in spec_options().items():
        value = getattr(args, opt[2:].replace("-", "_"))
        if value is None:
            continue
        if section == "gait" and name not in gait_fields:
            raise UsageError(f"{opt} does not apply to gait type '{gait_type}'")
        data.setdefault(section, {})[name] = value
    return Spec.model_validate(data)


class ProgressBar:
    """A one-line progress bar on stderr, shown only for runs longer than a second."""

    def __init__(self, stream=sys.stderr, delay: float = 1.0):
        self.stream, self.delay, self.t0, self.shown = stream, delay, time.monotonic(), False

    def __call__(self, fraction: float, message: str = "") -> None:
        if time.monotonic() - self.t0 < self.delay:
            return
        self.shown = True
        n = int(30 * min(max(fraction, 0.0), 1.0))
        self.stream.write(f"\r[{'#' * n}{'.' * (30 - n)}] {100 * fraction:5.1f}% {message[:40]:40s}")
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")


def cmd_simulate(args: argparse.Namespace) -> int:
    from fmu.steady import run

    spec = spec_from_args(args)
    bar = ProgressBar()
    result = run(spec, progress=bar, accelerate=not args.cold_start, keep_simulation=args.plot is not None)
    bar.close()
    if args.plot is not None:
        from fmu.plots import plot_run

        plot_run(result, args.plot)
        print(f"flexswim: wrote {args.plot}", file=sys.stderr)
    result.pop("simulation", None)
    if args.json:
        sys.stdout.write(json.dumps(result, allow_nan=False, default=_json_default) + "\n")
    else:
        _print_table(result)
    return 0 if result["converged"] else 1


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _print_table(result: dict) -> None:
    from fmu.steady import RESULT_FIELDS, TOWED_FIELDS

    for k in (*RESULT_FIELDS, *TOWED_FIELDS, "failure"):
        if k in result and k != "spec":
            v = result[k]
            print(f"{k:28s} {v:.6g}" if isinstance(v, float) else f"{k:28s} {v}")


def cmd_sweep(args: argparse.Namespace) -> int:
    from fmu import sweep

    source = args.preset
    if source in sweep.PRESETS:
        cases = sweep.preset_cases(source, quick=args.quick)
    else:
        path = Path(source)
        if not path.is_file():
            raise UsageError(f"{source!r} is neither a preset ({', '.join(sweep.PRESETS)}) nor a file")
        try:
            cases = sweep.load_sweep_file(path)
        except (OSError, json.JSONDecodeError, ValueError) as exc:
            if isinstance(exc, ValidationError):
                raise
            raise UsageError(f"{path}: {exc}") from exc
    out = args.out or Path(f"results/{Path(source).stem}{'-quick' if args.quick else ''}")
    bar = ProgressBar(delay=0.0)
    print(f"flexswim: {len(cases)} cases -> {out}", file=sys.stderr)
    doc = sweep.run_sweep(
        cases,
        cache_dir=args.cache or out / "cache",
        scheduler=args.scheduler,
        workers=args.workers,
        progress=lambda done, total, msg: bar(done / total, f"{done}/{total} cases"),
    )
    bar.close()
    paths = sweep.write_outputs(doc, out)
    prov = doc["provenance"]
    print(sweep.fit_table(doc["fit"]))
    failed = sum(1 for c in doc["cases"] if not c.get("converged"))
    print(
        f"flexswim: {len(doc['cases'])} cases ({prov['computed']} computed, {prov['cached']} cached, "
        f"{failed} not converged) in {prov['wall_time']:.1f} s; wrote {len(paths)} files to {out}",
        file=sys.stderr,
    )
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from fmu import sweep

    try:
        doc = json.loads(Path(args.results).read_text())
        cases = doc["cases"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise UsageError(f"{args.results}: not a sweep results file ({exc})") from exc
    doc["fit"] = sweep.fit_cases(cases)
    if args.json:
        sys.stdout.write(json.dumps(doc["fit"], allow_nan=False) + "\n")
    else:
        print(sweep.fit_table(doc["fit"]))
    if args.write:
        Path(args.results).write_text(json.dumps(doc, indent=1, allow_nan=False))
    return 0


def cmd_fmu_build(args: argparse.Namespace) -> int:
    if args.output.suffix != ".fmu":
        raise UsageError(f"--output {args.output}: an FMU file name must end in .fmu")
    try:
        from fmu.fmi import build_fmu
    except ImportError as exc:  # pythonfmu is an optional dependency
        raise UsageError(f"building an FMU needs the 'fmu' extra (pip install flexswim[fmu]): {exc}") from exc
    path = build_fmu(args.output)
    print(f"flexswim: wrote {path}", file=sys.stderr)
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    try:
        import uvicorn

        from service.app import create_app
        from service.settings import Settings
    except ImportError as exc:  # fastapi, uvicorn and distributed are an optional dependency
        raise UsageError(f"serving needs the 'service' extra (pip install flexswim[service]): {exc}") from exc
    given = {k: getattr(args, k) for k in ("host", "port", "db", "workers", "scheduler")}
    try:
        settings = Settings(**{k: v for k, v in given.items() if v is not None})
    except ValidationError as exc:
        raise UsageError("; ".join(e["msg"].removeprefix("Value error, ") for e in exc.errors())) from exc
    # One process only: the embedded cluster and the job store belong to it (no --workers, no --reload).
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="flexswim", description="Self-propelled flexible swimmer (2D panel method).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("simulate", help="run one case to steady state")
    add_spec_options(s)
    s.add_argument("--json", action="store_true", help="print the result as one JSON document")
    s.add_argument("--plot", type=Path, metavar="FILE.png", help="draw the speed transient and wake")
    s.add_argument(
        "--cold-start",
        action="store_true",
        help="start at the true mass (default: a lowered-mass first phase, same steady state, faster)",
    )
    s.set_defaults(func=cmd_simulate)

    w = sub.add_parser("sweep", help="run a preset or a sweep file, fit the scaling laws, draw figures")
    w.add_argument(
        "preset",
        metavar="PRESET|FILE.json",
        help="vortex-drag, pressure-drag, skin-friction, paper, or a file",
    )
    w.add_argument("--out", type=Path, help="output folder (default results/NAME)")
    w.add_argument(
        "--quick", action="store_true", help="reduced grids and coarse numerics (a first look, tests)"
    )
    w.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (default: embedded cluster)"
    )
    w.add_argument("--workers", type=int, help="embedded cluster size (default: the number of cores)")
    w.add_argument("--cache", type=Path, help="case-result cache folder (default OUT/cache)")
    w.set_defaults(func=cmd_sweep)

    f = sub.add_parser("fit", help="refit the stored cases of a sweep's results.json")
    f.add_argument("results", metavar="RESULTS.json")
    f.add_argument("--json", action="store_true", help="print the fit as one JSON document")
    f.add_argument("--write", action="store_true", help="store the new fit back into the file")
    f.set_defaults(func=cmd_fit)

    v = sub.add_parser("serve", help="run the REST service (one process; settings also from FLEXSWIM_*)")
    v.add_argument("--host", help="address to bind (default 127.0.0.1; others need API keys)")
    v.add_argument("--port", type=int, help="port (default 8000)")
    v.add_argument("--db", type=Path, metavar="PATH", help="job store (default flexswim-jobs.sqlite3)")
    v.add_argument("--workers", type=int, help="embedded cluster size (default: the number of cores)")
    v.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (default: embedded cluster)"
    )
    v.set_defaults(func=cmd_serve)

    m = sub.add_parser("fmu", help="the FMI 2.0 co-simulation FMU of the swimmer")
    msub = m.add_subparsers(dest="fmu_command", required=True, parser_class=_Parser)
    b = msub.add_parser("build", help="write the FMU (model name Swimmer)")
    b.add_argument(
        "-o", "--output", type=Path, default=Path("Swimmer.fmu"), help="FMU file (default Swimmer.fmu)"
    )
    b.set_defaults(func=cmd_fmu_build)
    return p


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except UsageError as exc:
        print(f"flexswim: error: {exc}", file=sys.stderr)
        return 2
    except ValidationError as exc:
        print(f"flexswim: invalid spec: {format_validation_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flexswim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
