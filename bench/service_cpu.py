"""Server CPU per request of `flexswim serve`, sequential requests from one client (psutil reads the
server process's CPU time): the embedded cluster (scheduler in the API process) against an external
`dask scheduler` with two `dask worker` processes at niceness +10 (`serve --scheduler`).

    python bench/service_cpu.py      # prints a Markdown table
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from support.devcluster import ProcessCluster, free_port, wait_healthy  # noqa: E402

FAST = {"panels": 10, "steps_per_period": 20, "max_periods": 3}
READS, SUBMISSIONS = 500, 200


def _cpu(proc: psutil.Process) -> float:
    t = proc.cpu_times()
    return t.user + t.system


def measure(url: str, server: psutil.Process) -> dict[str, float]:
    out = {}
    with httpx.Client(base_url=url, timeout=30) as c:
        job = c.post("/v1/jobs", json={"kind": "simulation", "spec": {"numerics": FAST}}).json()
        for _ in range(100):  # until it has finished: reads then meet an idle cluster
            if c.get(f"/v1/jobs/{job['id']}").json()["status"] in ("succeeded", "failed"):
                break
            time.sleep(0.1)
        for label, path in (("status read", f"/v1/jobs/{job['id']}"), ("listing", "/v1/jobs?limit=5")):
            c.get(path)
            cpu = _cpu(server)
            for _ in range(READS):
                c.get(path)
            out[label] = (_cpu(server) - cpu) / READS
        cpu = _cpu(server)
        for i in range(SUBMISSIONS):
            spec = {"gait": {"amplitude": 0.01 + i * 1e-5}, "numerics": FAST}
            assert c.post("/v1/jobs", json={"kind": "simulation", "spec": spec}).status_code == 202
        out["submission"] = (_cpu(server) - cpu) / SUBMISSIONS
    return out


def serve(tmp: Path, extra: list[str]) -> tuple[subprocess.Popen, str]:
    port = free_port()
    cmd = [
        sys.executable,
        "-m",
        "flexswim.clients.cli",
        "serve",
        "--port",
        str(port),
        "--db",
        str(tmp / "j.sqlite3"),
    ]
    proc = subprocess.Popen(cmd + extra, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    wait_healthy(url, proc)
    return proc, url


def main() -> int:
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = serve(Path(tmp), [])
        try:
            rows["embedded cluster (scheduler in the API process)"] = measure(url, psutil.Process(proc.pid))
        finally:
            proc.terminate()
            proc.wait(timeout=60)
    with tempfile.TemporaryDirectory() as tmp, ProcessCluster(workers=2, niceness=10) as cluster:
        proc, url = serve(Path(tmp), ["--scheduler", cluster.address])
        try:
            label = "external scheduler and workers (`serve --scheduler`)"
            rows[label] = measure(url, psutil.Process(proc.pid))
        finally:
            proc.terminate()
            proc.wait(timeout=60)
    print("| server | status read [ms CPU] | listing [ms CPU] | submission [ms CPU] |")
    print("|---|---|---|---|")
    for label, r in rows.items():
        ms = {k: v * 1e3 for k, v in r.items()}
        print(f"| {label} | {ms['status read']:.2f} | {ms['listing']:.2f} | {ms['submission']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
