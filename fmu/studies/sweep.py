"""Parameter sweeps: run a list of (study, Spec) cases on Dask with the result cache, fit them, write
the output files.

Each case runs :func:`run_case` in a Dask worker (an embedded LocalCluster by default, one
single-threaded worker process per core; an existing cluster given by its scheduler address or
scheduler file; or SLURM/PBS jobs started through dask-jobqueue, see :mod:`.cluster`).
Results are cached on disk under the case's content hash (:mod:`.cache`). A case that fails (no
convergence, non-finite state, a worker that died) is kept in the results with its reason and left
out of the fits. The service runs its jobs through the same :func:`run_case`, :func:`assemble_cases`
and :func:`fits.fit_cases`.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from flexswim.fmu import __version__
from flexswim.fmu.model.results import RESULT_FIELDS, TOWED_FIELDS, CaseResult
from flexswim.fmu.model.schema import Spec

from .cache import ResultCache
from .cluster import ClusterConfig
from .cost import longest_first
from .fits import fit_cases
from .presets import classify

Progress = Callable[[int, int, str], None]


# -- running ---------------------------------------------------------------------------------------
def run_case(
    spec: Spec | str,
    progress: Callable[..., None] | None = None,
    keep_simulation: bool = False,
    reraise: tuple[type[BaseException], ...] = (),
    observe: Callable[..., None] | None = None,
) -> CaseResult:
    """Run one case to steady state (in a worker, for the CLI's sweeps and the service alike).

    spec: a validated Spec or its JSON. progress(fraction, message) is called as the run goes on;
    an exception it raises whose type is in ``reraise`` (a cancellation, a time limit) propagates.
    Anything else never raises: a failure is a result with ``converged: false`` and its reason.
    keep_simulation: keep the Simulation in the result (``result.simulation``) for figures.
    observe: called with the Simulation after every solver step (steady.run's; a wake recorder).
    """
    from flexswim.fmu.model.steady import run

    t = time.perf_counter()
    try:
        if not isinstance(spec, Spec):
            spec = Spec.model_validate_json(spec)
        return run(spec, progress=progress, keep_simulation=keep_simulation, observe=observe)
    except reraise:
        raise
    except Exception as exc:  # a worker must report, not crash
        return CaseResult(
            converged=False, failure=f"{type(exc).__name__}: {exc}", wall_time=time.perf_counter() - t
        )


def case_document(spec_json: str) -> dict:
    """A sweep's Dask task: :func:`run_case` of a spec's JSON, as the JSON-ready result document."""
    return run_case(spec_json).document()


def assemble_cases(cases: Iterable[tuple[str | None, Spec]], results: Iterable[dict]) -> list[dict]:
    """The case list of a sweep result: each case's result with its spec (defaults filled), its study
    (the given one, or :func:`presets.classify`'s) and its content hash."""
    out = []
    for (study, spec), result in zip(cases, results, strict=True):
        res = dict(result)
        res.setdefault("spec", spec.model_dump(mode="json"))
        res["study"] = study or classify(spec)
        res["hash"] = spec.content_hash(__version__)
        out.append(res)
    return out


def dask_client(
    scheduler: str | None,
    workers: int | None,
    scheduler_file: str | Path | None = None,
    cluster: ClusterConfig | None = None,
    cases: int = 1,
):
    """(client, cluster) on one of four engines, the first one given wins:

    - ``scheduler``: a Client of the scheduler at that address (cluster is None);
    - ``scheduler_file``: a Client of the scheduler that wrote that JSON file (``dask scheduler
      --scheduler-file``, dask-mpi) (cluster is None);
    - ``cluster``: a new SLURM/PBS cluster of dask-jobqueue (:mod:`.cluster`) scaled to ``cases``
      workers at most; closing it cancels its jobs;
    - otherwise a new embedded LocalCluster of ``workers`` single-threaded processes, each at
      niceness +WORKER_NICENESS (the caller keeps its priority).
    The caller closes the client, then the cluster when it is not None.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="20s"), None
    if scheduler_file:
        if not Path(scheduler_file).is_file():
            raise FileNotFoundError(f"scheduler file {scheduler_file}: no such file")
        return Client(scheduler_file=str(scheduler_file), timeout="20s"), None
    if cluster is not None:
        jobs = cluster.start(cases)
        try:
            return Client(jobs), jobs
        except BaseException:
            jobs.close()
            raise
    local = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=":0",  # any free port: never collides with another cluster's 8787
        silence_logs=40,
    )
    client = Client(local)
    try:
        from .dask_plugins import LowPriority

        client.register_plugin(LowPriority())
    except BaseException:
        client.close()
        local.close()
        raise
    return client, local


def run_sweep(
    cases: Iterable[tuple[str | None, Spec]],
    cache_dir: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    scheduler_file: str | Path | None = None,
    cluster: ClusterConfig | None = None,
) -> dict:
    """Run every case (cached ones are read back), fit, and return the results document.

    The engine is :func:`dask_client`'s: ``scheduler`` (an address), ``scheduler_file``, ``cluster``
    (SLURM/PBS jobs, scaled to the uncached cases) or an embedded cluster of ``workers`` processes.
    """
    t0 = time.perf_counter()
    cache = ResultCache(cache_dir)
    cases = list(cases)  # assemble_cases labels each with its study
    keys = [spec.content_hash(__version__) for _, spec in cases]
    results: dict[str, dict] = {}
    for key in keys:
        hit = cache.get(key)
        if hit is not None:
            results[key] = hit
    todo = {k: spec for k, (_, spec) in zip(keys, cases, strict=True) if k not in results}
    computed = 0
    if todo:
        from distributed import as_completed

        client, engine = dask_client(scheduler, workers, scheduler_file, cluster, cases=len(todo))
        try:
            # The costliest cases first (submitted first, and at a higher priority), so that one slow
            # case does not finish the sweep alone (cost.py).
            order = longest_first(todo)
            futures = {
                client.submit(
                    case_document,
                    todo[k].model_dump_json(),
                    key=f"flexswim-case-{k}",
                    pure=False,
                    priority=len(order) - rank,
                ): k
                for rank, k in enumerate(order)
            }
            for fut in as_completed(futures):
                k = futures[fut]
                try:
                    res = fut.result()
                except Exception as exc:  # e.g. KilledWorker after repeated worker deaths
                    res = {"converged": False, "failure": f"worker failed: {type(exc).__name__}: {exc}"}
                results[k] = res
                if res.get("converged") or "failure" in res:
                    cache.put(k, res)
                computed += 1
                if progress:
                    progress(len(results), len(keys), f"St = {res.get('St')}")
        finally:
            client.close()
            if engine is not None:
                engine.close()
    out_cases = assemble_cases(cases, (results[key] for key in keys))
    return {
        "cases": out_cases,
        "fit": fit_cases(out_cases),
        "provenance": {
            "version": __version__,
            "computed": computed,
            "cached": len(keys) - computed,
            "wall_time": time.perf_counter() - t0,
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.platform()}",
            "scheduler": _engine_name(scheduler, workers, scheduler_file, cluster),
        },
    }


def _engine_name(
    scheduler: str | None,
    workers: int | None,
    scheduler_file: str | Path | None,
    cluster: ClusterConfig | None,
) -> str:
    """What ran the cases, for the provenance."""
    if scheduler:
        return scheduler
    if scheduler_file:
        return f"scheduler file {scheduler_file}"
    if cluster is not None:
        return (
            f"{cluster.kind} jobs of {cluster.cores} single-threaded workers (at most {cluster.max_workers})"
        )
    return f"embedded LocalCluster ({workers or os.cpu_count()} workers)"


# -- output ----------------------------------------------------------------------------------------
# One row per case: the scalar result fields, then the spec fields the presets vary.
SPEC_COLUMNS = {
    "cp": ("drag", "cp"),
    "alpha": ("drag", "alpha"),
    "length": ("body", "length"),
    "mass": ("body", "mass"),
    "frequency": ("gait", "frequency"),
    "viscosity": ("fluid", "viscosity"),
}
CSV_FIELDS = (
    "study",
    "hash",
    *(f for f in RESULT_FIELDS if f not in ("spec", "version")),
    *TOWED_FIELDS,  # empty for free swimmers
    *SPEC_COLUMNS,
    "wall_time",
    "failure",
)


def write_outputs(doc: dict, out_dir: str | Path, figures: bool = True) -> list[Path]:
    """results.json, cases.csv and the figures (PNG) into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "results.json", out / "cases.csv"]
    paths[0].write_text(json.dumps(doc, indent=1, allow_nan=False))
    with paths[1].open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        for c in doc["cases"]:
            s = c.get("spec", {})
            row = {k: c.get(k) for k in CSV_FIELDS}
            row.update({col: s.get(sec, {}).get(name) for col, (sec, name) in SPEC_COLUMNS.items()})
            w.writerow(row)
    if figures:
        from .figures import sweep_figures

        paths += sweep_figures(doc["cases"], doc["fit"], out)
    return paths
