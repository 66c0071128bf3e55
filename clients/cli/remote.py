"""The commands that talk to a running service through flexswim.clients.client: submit and jobs.

Exit codes: 0 success; 1 a job that did not succeed (or a simulation that did not converge), or a
service that cannot be reached or failed itself (:class:`ServiceUnreachable`, 5xx); 2 bad input,
found here or answered by the service with a 4xx (UsageError).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import UsageError
from .local import ProgressBar, dump_json, load_sweep_file, print_table
from .options import spec_from_args, spec_given
from .outputs import check_output_dir

if TYPE_CHECKING:  # httpx (under the client) is an optional dependency: imported when first used
    from flexswim.clients.client import Client, Job


class ServiceUnreachable(Exception):
    """The service could not be reached or failed itself: one line, exit code 1."""


def _service(args: argparse.Namespace, call: Callable[[Client], Any]) -> Any:
    """call(client) with the service's errors turned into the CLI's: a 4xx is bad input (exit 2),
    an unreachable service or a 5xx is exit 1."""
    try:
        import httpx
        from flexswim.clients.client import Client, ServiceError
    except ImportError as exc:  # httpx is part of the 'service' extra
        raise UsageError(f"talking to a service needs httpx (pip install flexswim[service]): {exc}") from exc
    try:
        with Client(args.url, api_key=args.api_key) as client:
            return call(client)
    except ServiceError as exc:
        if 400 <= exc.status < 500:
            raise UsageError(f"service: {exc.status} {exc.detail}") from exc
        raise ServiceUnreachable(f"service at {args.url} failed: {exc.status} {exc.detail}") from exc
    except httpx.TransportError as exc:
        reason = str(exc) or type(exc).__name__
        raise ServiceUnreachable(f"cannot reach the service at {args.url} ({reason})") from exc


def _sweep_body(source: str, quick: bool) -> dict:
    """The job body of --sweep PRESET (by name) or --sweep FILE.json (its cases, validated here)."""
    from flexswim.fmu.studies import presets

    if source in presets.PRESETS:
        return {"kind": "sweep", "preset": source, "quick": quick}
    path = Path(source)
    if not path.is_file():
        raise UsageError(f"--sweep {source!r} is neither a preset ({', '.join(presets.PRESETS)}) nor a file")
    if quick:
        raise UsageError("--quick applies to a preset only")
    cases = load_sweep_file(path)
    return {"kind": "sweep", "cases": [spec.model_dump(mode="json") for _study, spec in cases]}


def _job_line(job: Job, id_width: int = 0) -> str:
    """One job as a row: id, kind, status, progress [%], created (UTC, as the service gives it)."""
    return (
        f"{job.id:{id_width}s}  {job.kind:10s} {job.status:9s} {100 * job.progress:7.1f}%  "
        f"{job.created_at or ''}"
    )


def job_table(jobs: list[Job], status: str | None = None, offset: int = 0) -> list[str]:
    """The lines of ``flexswim jobs``: a header, then one row per job, or "no jobs" (naming the
    --status filter and the --offset, where given) for an empty list."""
    width = max([len(j.id) for j in jobs] + [2])
    header = f"{'ID':{width}s}  {'KIND':10s} {'STATUS':9s} {'PROGRESS':>8s}  CREATED"
    if jobs:
        return [header, *(_job_line(j, width) for j in jobs)]
    where = [f"with status {status}"] if status else []
    where += [f"at offset {offset}"] if offset else []
    return [header, " ".join(["no jobs", *where])]


def cmd_submit(args: argparse.Namespace) -> int:
    """flexswim submit: a simulation (spec options) or a sweep (--sweep); --wait for its result."""
    if args.sweep is not None:
        given = spec_given(args)
        if given:
            raise UsageError(f"{given[0]} does not apply to --sweep (put the specs in the sweep file)")
        body = _sweep_body(args.sweep, args.quick)
    else:
        if args.quick:
            raise UsageError("--quick applies to --sweep PRESET only")
        body = {"kind": "simulation", "spec": spec_from_args(args).model_dump(mode="json")}

    def run(client: Client) -> Job:
        job = client.submit(body)
        print(
            f"flexswim: job {job.id} {job.status}{' (deduplicated)' if job.deduplicated else ''}",
            file=sys.stderr,
        )
        if not args.wait:
            return job
        bar = ProgressBar(delay=0.0)
        try:
            return client.wait(job.id, progress=lambda f, status: bar(f, status))
        finally:
            bar.close()

    job = _service(args, run)
    if not args.wait:
        if args.json:
            dump_json(job.to_dict())
        else:
            print(_job_line(job))
        return 0
    if job.status != "succeeded":
        if args.json:
            dump_json(job.to_dict())
        print(f"flexswim: job {job.id} {job.status}: {job.error or 'no result'}", file=sys.stderr)
        return 1
    result = job.result or {}
    if args.json:
        dump_json(result)
    elif job.kind == "sweep":
        from flexswim.fmu.studies import fits

        print(fits.fit_table(result["fit"]))
    else:
        print_table(result)
    return 0 if job.kind == "sweep" or result.get("converged") else 1


def download_job(client: Client, job_id: str, folder: Path) -> list[Path]:
    """Write job ``job_id``'s files into ``folder`` (made if missing): ID.json (the job document),
    each figure as NAME.png, a simulation's time series as ID.csv and ID.h5, a finished sweep's
    results.json and cases.csv (as `flexswim sweep --out` writes them); the paths written."""
    job = client.get(job_id)
    folder.mkdir(parents=True, exist_ok=True)
    files = {f"{job.id}.json": (json.dumps(job.to_dict(), indent=1) + "\n").encode()}
    for name in client.figures(job.id):
        files[f"{name}.png"] = client.figure(job.id, name)
    if job.kind == "simulation" and job.result is not None:
        from flexswim.clients.client import ServiceError

        try:
            files[f"{job.id}.csv"] = client.timeseries(job.id, "csv")
            files[f"{job.id}.h5"] = client.timeseries(job.id, "hdf5")
        except ServiceError as exc:  # a result without a series: linear theory, a swimmer at rest
            if exc.status != 404:
                raise
    written = []
    for name, data in files.items():
        (folder / name).write_bytes(data)
        written.append(folder / name)
    if job.kind == "sweep" and job.result is not None:
        from flexswim.fmu.studies.sweep import write_outputs

        written += write_outputs(job.result, folder, figures=False)
    return written


def cmd_jobs(args: argparse.Namespace) -> int:
    """flexswim jobs: list the jobs (under a header; "no jobs" when there are none), or show, cancel
    (--cancel) or delete (--delete) job ID."""
    if args.cancel and args.delete:
        raise UsageError("--cancel and --delete: give one of them")
    if (args.cancel or args.delete) and args.id is None:
        raise UsageError(f"{'--cancel' if args.cancel else '--delete'} needs a job ID")
    if args.id is not None and args.status is not None:
        raise UsageError("--status filters the list: give it without an ID")
    if args.download is not None:
        if args.id is None or args.cancel or args.delete:
            raise UsageError("--download DIR needs a job ID, without --cancel or --delete")
        check_output_dir(args.download, "--download")
        written = _service(args, lambda c: download_job(c, args.id, args.download))
        if args.json:
            dump_json({"id": args.id, "files": [str(p) for p in written]})
        else:
            print("\n".join(str(p) for p in written))
        return 0
    if args.id is None:
        jobs = _service(args, lambda c: c.list(status=args.status, limit=args.limit, offset=args.offset))
        if args.json:
            dump_json([j.to_dict() for j in jobs])
        else:
            print("\n".join(job_table(jobs, args.status, args.offset)))
        return 0
    if args.delete:
        _service(args, lambda c: c.delete(args.id))
        if args.json:
            dump_json({"id": args.id, "deleted": True})
        else:
            print(f"flexswim: deleted job {args.id}", file=sys.stderr)
        return 0
    job = _service(args, lambda c: c.cancel(args.id) if args.cancel else c.get(args.id))
    if args.json:
        dump_json(job.to_dict())
    else:
        print(_job_line(job))
        if job.error:
            print(f"error: {job.error}")
        if job.result and job.kind == "simulation":
            print_table(job.result)
    return 0
