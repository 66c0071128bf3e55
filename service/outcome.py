"""What a job's results come to: a case's result as the runner records it (a failure when the task
raised or returned no finite result), a finished job's outcome (a simulation's result, a sweep's
cases fitted and drawn), and the partial result of a sweep ended before all its cases were back.

Pure functions of what has come back: the rooms of the runner call them, and write what they return.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from flexswim.fmu.model.schema import Spec

from .drawing import sweep_figure_bytes
from .running import FitFn, Outcome, Running
from .tasks import jsonable

log = logging.getLogger("flexswim.service")


def nonfinite_fields(result: dict[str, Any]) -> list[str]:
    """Top-level numbers of a result that are NaN or infinite."""
    return [k for k, v in result.items() if isinstance(v, float) and not math.isfinite(v)]


def stripped(result: dict[str, Any]) -> dict[str, Any]:
    """A case's result without what the task passes to the runner only (keys starting with _)."""
    return {k: v for k, v in result.items() if not k.startswith("_")}


def task_failure(exc: BaseException) -> dict[str, Any]:
    """The result of a case whose task raised (or KilledWorker after repeated worker deaths)."""
    return {"converged": False, "failure": f"the task failed: {type(exc).__name__}: {exc}"}


def as_result(res: object) -> dict[str, Any]:
    """What a task returned, as a result: a failure if it is no dict."""
    if not isinstance(res, dict):
        return {"converged": False, "failure": f"the case returned {type(res).__name__}, not a result"}
    return res


def finite(res: dict[str, Any]) -> dict[str, Any]:
    """A result is finite or it is a failure: NaN never reaches a client as a number."""
    bad = nonfinite_fields(res)
    if not bad:
        return res
    res = dict(res, converged=False, St=None)
    res["failure"] = f"non-finite numbers in the result ({', '.join(bad)})" + (
        f"; {res['failure']}" if res.get("failure") else ""
    )
    return res


def _assembled(cases: list[dict[str, Any]], results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A sweep's cases with their results, as the CLI's sweeps give them (assemble_cases adds each
    case's validated spec, study and hash)."""
    from flexswim.fmu.studies.sweep import assemble_cases

    specs = [(case.get("study"), Spec.model_validate(case["spec"])) for case in cases]
    assembled: list[dict[str, Any]] = assemble_cases(specs, [stripped(r) for r in results])
    return assembled


def job_outcome(job_id: str, state: Running, fit: FitFn) -> Outcome:
    """(status, result, error, figures) of a job whose cases are all back."""
    if state.kind == "simulation":
        figures = state.results[0].get("_figures") or {}
        res = stripped(state.results[0])
        if res.get("St") is None and res.get("failure"):
            return Outcome("failed", jsonable(res), res["failure"], {})
        return Outcome("succeeded", jsonable(res), None, figures)
    cases = _assembled(state.cases, [state.results[i] for i in range(len(state.cases))])
    try:
        fitted = fit(cases)
    except Exception as exc:  # noqa: BLE001 - a bug in the fit fails the job, but keeps its cases
        log.exception("job %s: fit", job_id)
        error = f"the fit failed: {type(exc).__name__}: {exc}"
        fitted = {"n_cases": len(cases), "n_used": 0, "notes": [error]}
        return Outcome("failed", jsonable({"cases": cases, "fit": fitted}), error, {})
    try:
        drawn = sweep_figure_bytes(cases, fitted)
    except Exception:  # noqa: BLE001 - the numbers matter more than the pictures
        log.exception("job %s: sweep figures", job_id)
        drawn = {}
    return Outcome("succeeded", jsonable({"cases": cases, "fit": fitted}), None, drawn)


def partial_result(
    job_id: str, state: Running, done: dict[int, dict[str, Any]], fit: FitFn
) -> dict[str, Any] | None:
    """The result of a sweep ended before all its cases were back, from ``done`` (the results of
    ``state`` so far, read under the runner's lock): the finished cases (each with ``case``, its index
    in the sweep), their fit (which fits only what has enough points, as for a whole sweep) and
    ``partial`` (cases done and in all). None for a simulation, or if no case had finished."""
    if state.kind != "sweep" or not done:
        return None
    order = sorted(done)
    cases = _assembled([state.cases[i] for i in order], [done[i] for i in order])
    for i, case in zip(order, cases, strict=True):
        case["case"] = i
    try:
        fitted = fit(cases)
    except Exception as exc:  # noqa: BLE001 - the cases matter more than their fit
        log.exception("job %s: fit of the finished cases", job_id)
        fitted = {"n_cases": len(cases), "n_used": 0, "notes": [f"not fitted ({type(exc).__name__}: {exc})"]}
    partial = {"cases_done": len(cases), "cases_total": len(state.cases)}
    result: dict[str, Any] = jsonable({"cases": cases, "fit": fitted, "partial": partial})
    return result
