"""The argument parser of the ``flexswim`` command: its subcommands and their options.

Each subcommand's ``func`` default is the function that runs it (flexswim.clients.cli.local for the
commands that compute here, flexswim.clients.cli.remote for those that talk to a service). A parse
error raises :class:`UsageError` (one line, exit code 2) instead of argparse's usage and exit.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import NoReturn

from flexswim.fmu.studies.cluster import CLUSTER_KINDS

from .errors import UsageError

# The service a client talks to by default (as flexswim.clients.client.DEFAULT_URL, not imported
# from there: that module needs httpx, an optional dependency).
DEFAULT_URL = "http://127.0.0.1:8000"
JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise UsageError (argparse would print the usage and exit)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _workers(text: str) -> int:
    """--workers: a whole number of embedded Dask workers, at least 1 (0 or a negative count would
    start no worker, and the sweep would wait for one forever)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {n}")
    return n


def _add_service_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--url",
        default=os.environ.get("FLEXSWIM_URL", DEFAULT_URL),
        help=f"the service (default $FLEXSWIM_URL or {DEFAULT_URL})",
    )
    p.add_argument(
        "--api-key",
        default=os.environ.get("FLEXSWIM_API_KEY"),
        metavar="KEY",
        help="API key (default $FLEXSWIM_API_KEY)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON document")


def _add_scheduler_options(p: argparse.ArgumentParser):
    """--scheduler ADDRESS | --scheduler-file PATH (one or the other); returns their group."""
    engine = p.add_mutually_exclusive_group()
    engine.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (default: embedded cluster)"
    )
    engine.add_argument(
        "--scheduler-file",
        type=Path,
        metavar="PATH",
        help="the JSON file an existing Dask scheduler wrote (dask scheduler --scheduler-file, dask-mpi)",
    )
    return engine


def _version() -> str:
    """The installed distribution's version (the model version when run from a source tree)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("flexswim")
    except PackageNotFoundError:
        from flexswim.fmu import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand: simulate, sweep, fit, serve, submit, jobs, fmu build."""
    # Imported here, not at the top: building the parser should not import what the commands need.
    from . import local, remote
    from .options import add_spec_options

    p = _Parser(prog="flexswim", description="Self-propelled flexible swimmer (2D panel method).")
    p.add_argument("--version", action="version", version=f"flexswim {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser(
        "simulate",
        help="run one case to steady state",
        description="Run one case to steady state. Exit 0 steady, 1 not steady (or an output that "
        "could not be written after the run: the result is still printed), 2 bad input (checked "
        "before the run, outputs included). The progress bar on stderr estimates the share of the "
        "work done from the residual's decay and the wake's way to its cutoff.",
    )
    add_spec_options(s)
    s.add_argument("--json", action="store_true", help="print the result as one JSON document")
    s.add_argument(
        "--plot",
        type=Path,
        metavar="FILE.png|svg|pdf",
        help="draw the speed transient and the wake; the format follows the extension (PNG, SVG or "
        "PDF). A fast start (the default; see --cold-start) is shaded and named in the legend: it is "
        "not physical. The folder must exist and be writable (checked before the run)",
    )
    s.add_argument(
        "--timeseries",
        type=Path,
        metavar="FILE.csv|h5",
        help="write the time series, one row per solver step (plus t = 0): t [s], U, V [m/s], x, y [m], "
        "thrust, lateral_force, drag [N/m], power [W/m] (the body's deformation power), moment [N.m/m]. "
        ".csv: a '#' line with units and the spec JSON, then the columns; .h5/.hdf5: one dataset per "
        "column with its unit, the spec as an attribute and the last wake (see "
        "flexswim.fmu.studies.timeseries)",
    )
    s.add_argument(
        "--animate",
        type=Path,
        metavar="FILE.gif|mp4",
        help="write the wake in motion: the body and its vortices (coloured by circulation) in a window "
        "that follows the swimmer, over the speed trace; GIF or MP4 (H.264) by the extension",
    )
    s.add_argument(
        "--frames-per-period",
        type=int,
        default=None,
        metavar="N",
        help="wake frames kept per beat period, 1 to 100: for --animate (default 4; a 12-frames-per-second "
        "file) and, given with an HDF5 --timeseries, written there as its wake history (group "
        "wake_history: every frame's vortices and body stations)",
    )
    s.add_argument(
        "--cold-start",
        action="store_true",
        help="start at the true mass (default: a lowered-mass first phase, same steady state, faster)",
    )
    s.set_defaults(func=local.cmd_simulate)

    w = sub.add_parser("sweep", help="run a preset or a sweep file, fit the scaling laws, draw figures")
    w.add_argument(
        "preset",
        metavar="PRESET|FILE.json",
        help="vortex-drag, pressure-drag, skin-friction, paper, or a file: a list of specs, "
        '{"cases": [spec, ...]} or {"base": spec, "grid": {"section.field": [values, ...]}} (no other '
        "top-level keys; an error names the case by its index, from 0)",
    )
    w.add_argument(
        "--out", type=Path, help="output folder (default results/NAME; created, and checked writable, first)"
    )
    w.add_argument(
        "--quick", action="store_true", help="reduced grids and coarse numerics (a first look, tests)"
    )
    engine = _add_scheduler_options(w)
    engine.add_argument(
        "--cluster",
        choices=CLUSTER_KINDS,
        help="submit the workers as SLURM or PBS jobs (dask-jobqueue; needs the 'hpc' extra)",
    )
    w.add_argument(
        "--cluster-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="with --cluster, repeatable: cores (workers per job), memory (per worker), walltime, "
        "max-workers, venv, queue, account, interface, local-directory, log-directory, job-extra, prologue",
    )
    w.add_argument("--workers", type=_workers, help="embedded cluster size, >= 1 (default: the cores)")
    w.add_argument("--cache", type=Path, help="case-result cache folder (default OUT/cache)")
    w.add_argument(
        "--spec",
        type=Path,
        metavar="FILE.json",
        help="a partial spec merged into every case (e.g. docs/paper-scheme.json: the paper's scheme)",
    )
    w.set_defaults(func=local.cmd_sweep)

    f = sub.add_parser("fit", help="refit the stored cases of a sweep's results.json")
    f.add_argument("results", metavar="RESULTS.json")
    f.add_argument("--json", action="store_true", help="print the fit as one JSON document")
    f.add_argument("--write", action="store_true", help="store the new fit back into the file")
    f.set_defaults(func=local.cmd_fit)

    v = sub.add_parser(
        "serve",
        help="run the REST service (its job runner in a child process; settings also from FLEXSWIM_*)",
    )
    v.add_argument("--host", help="address to bind (default 127.0.0.1; others need API keys)")
    v.add_argument("--port", type=int, help="port (default 8000)")
    v.add_argument("--db", type=Path, metavar="PATH", help="job store (default flexswim-jobs.sqlite3)")
    v.add_argument("--workers", type=_workers, help="embedded cluster size, >= 1 (default: the cores)")
    v.add_argument(
        "--runner",
        choices=("process", "inline"),
        help="where jobs are run from: a child process, which does all the Dask work off the API process "
        "(process, the default), or threads of the API process (inline)",
    )
    _add_scheduler_options(v)
    v.set_defaults(func=local.cmd_serve)

    u = sub.add_parser("submit", help="submit a simulation or a sweep to a running service")
    add_spec_options(u)
    u.add_argument("--sweep", metavar="PRESET|FILE.json", help="submit a sweep (a preset or a sweep file)")
    u.add_argument("--quick", action="store_true", help="with --sweep PRESET: the reduced grid")
    u.add_argument("--wait", action="store_true", help="wait for the result (progress bar on stderr)")
    _add_service_options(u)
    u.set_defaults(func=remote.cmd_submit)

    j = sub.add_parser("jobs", help="list, show, cancel or delete the jobs of a running service")
    j.add_argument("id", nargs="?", metavar="ID", help="one job (default: list them, under a header)")
    j.add_argument("--status", choices=JOB_STATUSES)
    j.add_argument("--limit", type=int, default=50, help="list at most this many (default 50)")
    j.add_argument("--offset", type=int, default=0, help="skip this many (default 0)")
    j.add_argument("--cancel", action="store_true", help="cancel job ID")
    j.add_argument("--delete", action="store_true", help="delete job ID (finished jobs only)")
    j.add_argument(
        "--download",
        type=Path,
        metavar="DIR",
        help="write job ID's files into DIR: ID.json (the job), its figures (NAME.png), a simulation's time "
        "series (ID.csv, ID.h5), a sweep's results.json and cases.csv",
    )
    _add_service_options(j)
    j.set_defaults(func=remote.cmd_jobs)

    m = sub.add_parser("fmu", help="the co-simulation FMU of the swimmer (FMI 2.0 or 3.0)")
    msub = m.add_subparsers(dest="fmu_command", required=True, parser_class=_Parser)
    b = msub.add_parser("build", help="write the FMU (model name Swimmer)")
    b.add_argument(
        "-o", "--output", type=Path, default=Path("Swimmer.fmu"), help="FMU file (default Swimmer.fmu)"
    )
    b.add_argument(
        "--fmi",
        type=int,
        choices=(2, 3),
        default=2,
        help="FMI version: 2 (pythonfmu) or 3 (pythonfmu3); default 2",
    )
    b.set_defaults(func=local.cmd_fmu_build)
    return p
