"""The service's latency and throughput targets, measured while the workers compute: status read
p99 under 20 ms and submission p99 under 50 ms at 8 clients, and 300 submissions/s.

Five set-ups, each a fresh `flexswim serve` on a fresh store with 2 workers at niceness +10: the
job runner inline (threads of the API process, `FLEXSWIM_RUNNER=inline`) or in its own process (the
default), each with the embedded cluster (its scheduler in the runner) and with an external `dask
scheduler` process, and with the light raw HTTP/1.1 client of tests/support/loadtest.py or httpx. In
each: 8 clients x 50 rounds of (submit a new small job, read its status), then a
burst of 1000 submissions; the jobs (about 20 ms of work each) keep both workers busy throughout.
CPU seconds per request are read (psutil) for the load generator (this process), the API process,
the runner process, the Dask workers (the embedded cluster's processes, or the external ones) and
the external scheduler, so the report shows who spends the two cores.

    python bench/service_targets.py --json now.json [--compare before.json] [--only SETUP]
        [--env FLEXSWIM_NAME=VALUE]

``--compare`` adds a before/now table from an earlier run's JSON (the same script on another tree);
``--median A.json B.json ...`` prints the median over such runs (no measurement).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import tempfile
from functools import partial
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the test tools (tests/support)

from support import loadtest  # noqa: E402
from support.devcluster import (  # noqa: E402
    ProcessCluster,
    free_port,
    runner_processes,
    start_service,
    wait_healthy,
)

SETUPS = {  # label: (scheduler, client, runner)
    "inline runner, embedded cluster, raw clients": ("embedded", "raw", "inline"),
    "inline runner, external scheduler, raw clients": ("external", "raw", "inline"),
    "runner process, embedded cluster, httpx clients": ("embedded", "httpx", "process"),
    "runner process, embedded cluster, raw clients": ("embedded", "raw", "process"),
    "runner process, external scheduler, raw clients": ("external", "raw", "process"),
}


def _cpu(p: psutil.Process) -> float:
    t = p.cpu_times()
    return t.user + t.system


def _group_cpu(procs: list[psutil.Process]) -> float:
    total = 0.0
    for p in procs:
        try:
            total += _cpu(p)
        except psutil.Error:  # gone (a worker restarted): its time is lost, a lower bound then
            pass
    return total


def _phases(url: str, api: psutil.Process, client: str, others: dict) -> dict:
    """The two phases; ``others``: {name: a function returning that group's processes}, read after
    the warm-up (the embedded cluster's workers are the API process's children by then)."""
    loadtest.latency(url, clients=2, rounds=5, client=client)  # warm-up: connections, numba in the workers
    loadtest.wait_until_idle(url, timeout=900)
    groups = {name: find() for name, find in others.items()}
    out = {}
    for phase in ("latency", "burst"):
        before = _cpu(api)
        before_groups = {name: _group_cpu(procs) for name, procs in groups.items()}
        if phase == "latency":
            report = loadtest.latency(url, clients=8, rounds=50, client=client)
        else:
            report = loadtest.burst(url, n=1000, clients=8, client=client)
        s = report.summary()
        out[phase] = {
            "wall_s": s["wall_s"],
            "requests": s["requests"],
            "per_s": s["throughput_per_s"],
            "client_cpu_ms": s["client_cpu_ms_per_request"],
            "api_cpu_ms": 1e3 * (_cpu(api) - before) / s["requests"],
            "other_cpu_ms": {
                name: 1e3 * (_group_cpu(procs) - before_groups[name]) / s["requests"]
                for name, procs in groups.items()
            },
            "server_errors": s["server_errors"],
            "by_kind": {k: {"p50": v["p50_ms"], "p99": v["p99_ms"]} for k, v in s["by_kind"].items()},
        }
        loadtest.wait_until_idle(url, timeout=900)
    return out


def run_setup(scheduler: str, client: str, runner: str, extra: dict | None = None) -> dict:
    with tempfile.TemporaryDirectory(prefix="flexswim-targets-") as tmp, contextlib.ExitStack() as stack:
        env = {"FLEXSWIM_MAX_QUEUED": "5000", "FLEXSWIM_RUNNER": runner, **(extra or {})}
        if scheduler == "external":
            cluster = stack.enter_context(ProcessCluster(workers=2, niceness=10))
            env["FLEXSWIM_SCHEDULER"] = cluster.address
        port = free_port()
        proc = start_service(Path(tmp) / "jobs.sqlite3", port, env=env, workers=2, cwd=ROOT)
        try:
            url = f"http://127.0.0.1:{port}"
            wait_healthy(url, proc)
            api = psutil.Process(proc.pid)

            runner_procs = partial(runner_processes, proc.pid)  # the runner process (none when inline)
            others = {"runner process": runner_procs} if runner == "process" else {}
            if scheduler == "external":
                others["workers"] = lambda: _tree([w.pid for w in cluster.workers])
                others["scheduler"] = lambda: _tree([cluster.scheduler.pid])
            elif runner == "process":  # the embedded cluster's nannies and workers: the runner's children
                others["workers"] = lambda: [c for r in runner_procs() for c in r.children(recursive=True)]
            else:  # ... or the API process's
                others["workers"] = lambda: api.children(recursive=True)
            return _phases(url, api, client, others)
        finally:
            proc.terminate()
            proc.wait(timeout=60)


def _tree(pids: list[int]) -> list[psutil.Process]:
    procs = [psutil.Process(pid) for pid in pids]
    return procs + [c for p in procs for c in p.children(recursive=True)]


def cpu_table(results: dict) -> list[str]:
    """Where the CPU goes during the burst: ms of CPU per submission of each process group, and
    their sum against the two cores' capacity over the burst's wall time."""
    lines = [
        "| set-up | API process | runner process | Dask workers (niceness +10) | external scheduler "
        "| load generator | sum [ms/sub] | two cores' capacity [ms/sub] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r in results.items():
        b = r["burst"]
        other = b.get("other_cpu_ms", {})
        parts = [
            b["api_cpu_ms"],
            other.get("runner process", 0.0),
            other.get("workers", 0.0),
            other.get("scheduler", 0.0),
            b["client_cpu_ms"],
        ]
        home = "runner process" if "runner process" in other else "API process"
        runner = f"{other['runner process']:.2f}" if "runner process" in other else "(in the API process)"
        sched = f"{other['scheduler']:.2f}" if "scheduler" in other else f"(in the {home})"
        lines.append(
            f"| {label} | {parts[0]:.2f} | {runner} | {parts[2]:.2f} | {sched} | {parts[4]:.2f} "
            f"| {sum(parts):.2f} | {2e3 / b['per_s']:.2f} |"
        )
    return lines


def table(results: dict) -> list[str]:
    lines = [
        "| set-up | status p50 / p99 [ms] | submit p50 / p99 [ms] | burst [subs/s] | burst submit p99 [ms] "
        "| load generator CPU, rounds / burst [ms/req] | API process CPU, rounds / burst [ms/req] |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, r in results.items():
        lat, bur = r["latency"], r["burst"]
        st, su, bs = lat["by_kind"]["status"], lat["by_kind"]["submit"], bur["by_kind"]["submit"]
        lines.append(
            f"| {label} | {st['p50']:.1f} / {st['p99']:.1f} | {su['p50']:.1f} / {su['p99']:.1f} "
            f"| {bur['per_s']:.0f} | {bs['p99']:.1f} "
            f"| {lat['client_cpu_ms']:.2f} / {bur['client_cpu_ms']:.2f} "
            f"| {lat['api_cpu_ms']:.2f} / {bur['api_cpu_ms']:.2f} |"
        )
    return lines


def median_of(runs: list[dict]) -> dict:
    """The element-wise median of several runs' results (the same set-ups in each)."""

    def med(values):
        first = values[0]
        if isinstance(first, dict):
            return {k: med([v[k] for v in values]) for k in first}
        return statistics.median(values)

    return {label: med([r[label] for r in runs]) for label in runs[0]}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", type=Path, help="write the measurements here")
    p.add_argument("--compare", type=Path, help="an earlier run's JSON: print a before/now table")
    p.add_argument("--only", choices=list(SETUPS), action="append", help="run only these set-ups")
    p.add_argument("--median", type=Path, nargs="+", help="print the median of these runs' JSON and stop")
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="FLEXSWIM_NAME=VALUE",
        help="a setting of every service started (repeatable), e.g. FLEXSWIM_ACCESS_LOG=1",
    )
    a = p.parse_args(argv)
    if a.median:
        med = median_of([json.loads(f.read_text()) for f in a.median])
        print("\n".join(table(med)))
        if all("other_cpu_ms" in r["burst"] for r in med.values()):
            print("\nCPU per submission in the burst [ms]:")
            print("\n".join(cpu_table(med)))
        return 0
    extra = dict(e.split("=", 1) for e in a.env)
    results = {label: run_setup(*SETUPS[label], extra) for label in (a.only or SETUPS)}
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))
    print("\n".join(table(results)))
    print("\nCPU per submission in the burst [ms]:")
    print("\n".join(cpu_table(results)))
    if a.compare:
        before = json.loads(a.compare.read_text())
        print("\nbefore:")
        print("\n".join(table({k: v for k, v in before.items() if k in results})))
    errors = sum(r[ph]["server_errors"] for r in results.values() for ph in ("latency", "burst"))
    print(f"\n5xx answers other than the configured 503: {errors}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
