"""A bounded load generator for a running flexswim service (loopback benchmarks and the load test).

Every phase makes a fixed number of requests from ``clients`` concurrent connections (asyncio +
httpx) and reports, per kind of request, the count, p50/p99 latency and the status codes seen:

- :func:`latency`: each client submits a new small simulation job and reads its status, ``rounds``
  times (submit and status latencies);
- :func:`burst`: ``n`` distinct submissions as fast as the clients can send them (how many were
  accepted, refused with the configured 503, or failed);
- :func:`mixed`: submissions, status polls and server-sent-event listeners in a fixed proportion.

Jobs are distinct small simulations (4 panels, T/8, 2 periods: about 20 ms of work each), told apart
by their amplitude, so none is deduplicated. ``python -m support.loadtest URL`` runs all three.

Two clients: httpx's AsyncClient (the default, what a Python user would write), and ``client="raw"``
for :func:`latency` and :func:`burst`: one keep-alive HTTP/1.1 connection per client over asyncio
streams, which costs a tenth of httpx's CPU per request. On two shared cores the load generator
competes with the server it measures, so the report also gives its own CPU time per request
(``client_cpu_ms_per_request``).
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import statistics
import time
import urllib.parse
from collections import Counter
from dataclasses import dataclass, field

import httpx

TINY = {"panels": 4, "steps_per_period": 8, "max_periods": 2}
_serial = itertools.count()


def tiny_job(tag: int | None = None) -> dict:
    """A distinct small simulation job body (its amplitude is 0.05 + 1e-7 x a serial number)."""
    n = next(_serial) if tag is None else tag
    return {"kind": "simulation", "spec": {"gait": {"amplitude": 0.05 + 1e-7 * n}, "numerics": TINY}}


@dataclass
class Tally:
    """Latencies [s] and status codes of one kind of request."""

    latencies: list[float] = field(default_factory=list)
    statuses: Counter = field(default_factory=Counter)
    errors: Counter = field(default_factory=Counter)  # transport errors by exception name

    def add(self, t: float, status: int) -> None:
        self.latencies.append(t)
        self.statuses[status] += 1

    def quantile(self, q: float) -> float:
        if not self.latencies:
            return float("nan")
        if len(self.latencies) == 1:
            return self.latencies[0]
        return statistics.quantiles(self.latencies, n=100, method="inclusive")[round(q * 100) - 1]

    def summary(self) -> dict:
        return {
            "count": len(self.latencies) + sum(self.errors.values()),
            "p50_ms": 1e3 * self.quantile(0.5),
            "p99_ms": 1e3 * self.quantile(0.99),
            "statuses": dict(sorted(self.statuses.items())),
            "transport_errors": dict(self.errors),
        }


@dataclass
class Report:
    clients: int
    wall: float = 0.0
    client_cpu: float = 0.0  # this process's CPU time over the phase [s]
    tallies: dict[str, Tally] = field(default_factory=dict)
    accepted: list[str] = field(default_factory=list)  # ids of the jobs answered 202

    def tally(self, name: str) -> Tally:
        return self.tallies.setdefault(name, Tally())

    def server_errors(self) -> int:
        """5xx answers other than the configured 503 (queue full or store unavailable)."""
        return sum(n for t in self.tallies.values() for s, n in t.statuses.items() if s >= 500 and s != 503)

    def summary(self) -> dict:
        requests = sum(len(t.latencies) for t in self.tallies.values())
        return {
            "clients": self.clients,
            "wall_s": self.wall,
            "requests": requests,
            "throughput_per_s": requests / self.wall if self.wall else float("nan"),
            "client_cpu_ms_per_request": 1e3 * self.client_cpu / requests if requests else float("nan"),
            "accepted_jobs": len(set(self.accepted)),
            "server_errors": self.server_errors(),
            "by_kind": {k: t.summary() for k, t in self.tallies.items()},
        }


_dumps = json.dumps  # RawClient.post takes httpx's keyword json=, which hides the module there


class _RawResponse:
    def __init__(self, status: int, body: bytes):
        self.status_code, self._body = status, body

    def json(self):
        return json.loads(self._body)


class RawClient:
    """One keep-alive HTTP/1.1 connection over asyncio streams, with just what the load phases send
    (JSON bodies, Content-Length answers): a load generator that costs little CPU per request."""

    def __init__(self, url: str, headers: dict[str, str]):
        u = urllib.parse.urlsplit(url)
        self.host, self.port = u.hostname, u.port or 80
        self.extra = "".join(f"{k}: {v}\r\n" for k, v in headers.items())
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def _request(self, method: str, path: str, body: bytes = b"") -> _RawResponse:
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
        head = f"{method} {path} HTTP/1.1\r\nHost: {self.host}\r\n{self.extra}"
        if body:
            head += f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n"
        self.writer.write(head.encode() + b"\r\n" + body)
        status = int((await self.reader.readline()).split()[1])
        length = 0
        while (line := await self.reader.readline()) not in (b"\r\n", b""):
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        return _RawResponse(status, await self.reader.readexactly(length) if length else b"")

    async def post(self, path: str, json: dict) -> _RawResponse:
        return await self._request("POST", path, _dumps(json).encode())

    async def get(self, path: str) -> _RawResponse:
        return await self._request("GET", path)

    async def aclose(self) -> None:
        if self.writer is not None:
            self.writer.close()
            await self.writer.wait_closed()


TRANSPORT_ERRORS = (httpx.HTTPError, OSError, asyncio.IncompleteReadError, ValueError)


async def _timed(report: Report, kind: str, call) -> httpx.Response | None:
    t = time.perf_counter()
    try:
        r = await call()
    except TRANSPORT_ERRORS as exc:
        report.tally(kind).errors[type(exc).__name__] += 1
        return None
    report.tally(kind).add(time.perf_counter() - t, r.status_code)
    return r


async def _submit(http: httpx.AsyncClient, report: Report) -> str | None:
    r = await _timed(report, "submit", lambda: http.post("/v1/jobs", json=tiny_job()))
    if r is not None and r.status_code == 202:
        report.accepted.append(r.json()["id"])
        return r.json()["id"]
    return None


async def _status(http: httpx.AsyncClient, report: Report, job_id: str) -> None:
    await _timed(report, "status", lambda: http.get(f"/v1/jobs/{job_id}"))


async def _listen(http: httpx.AsyncClient, report: Report, job_id: str, hold: float) -> None:
    """Open the job's events stream, read it for up to ``hold`` s (or to its end), close it."""

    async def drain(r: httpx.Response) -> None:
        async for _ in r.aiter_lines():
            pass

    async def call():
        async with http.stream("GET", f"/v1/jobs/{job_id}/events") as r:
            try:
                await asyncio.wait_for(drain(r), hold)
            except TimeoutError:
                pass  # held long enough: hang up
            return r

    await _timed(report, "events", call)


def _clients(url: str, n: int, api_key: str | None, client: str = "httpx") -> list:
    headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
    if client == "raw":
        return [RawClient(url, headers) for _ in range(n)]
    limits = httpx.Limits(max_connections=1)  # one connection per client: n concurrent connections
    return [httpx.AsyncClient(base_url=url, timeout=60, headers=headers, limits=limits) for _ in range(n)]


async def _run(url: str, clients: int, api_key: str | None, work, client: str = "httpx") -> Report:
    report = Report(clients)
    https = _clients(url, clients, api_key, client)
    t, cpu = time.perf_counter(), time.process_time()
    try:
        await asyncio.gather(*(work(i, http, report) for i, http in enumerate(https)))
    finally:
        report.wall = time.perf_counter() - t
        report.client_cpu = time.process_time() - cpu
        await asyncio.gather(*(h.aclose() for h in https))
    return report


def latency(
    url: str, clients: int = 8, rounds: int = 50, api_key: str | None = None, client: str = "httpx"
) -> Report:
    """Each client: submit a new job, then read its status; ``rounds`` times. client: "httpx" or "raw"."""

    async def work(i, http, report):
        for _ in range(rounds):
            job_id = await _submit(http, report)
            if job_id:
                await _status(http, report, job_id)

    return asyncio.run(_run(url, clients, api_key, work, client))


def burst(
    url: str, n: int = 1000, clients: int = 8, api_key: str | None = None, client: str = "httpx"
) -> Report:
    """``n`` distinct submissions, split over the clients, sent back to back. client: "httpx" or "raw"."""

    async def work(i, http, report):
        for _ in range(n // clients + (i < n % clients)):
            await _submit(http, report)

    return asyncio.run(_run(url, clients, api_key, work, client))


def mixed(
    url: str,
    requests: int = 800,
    clients: int = 8,
    hold: float = 0.5,
    api_key: str | None = None,
) -> Report:
    """``requests`` requests in all, per client a fixed cycle of 10: 3 submissions, 6 status polls
    and one events listener (held up to ``hold`` s) on the client's latest job."""
    cycle = [
        "submit",
        "status",
        "status",
        "submit",
        "status",
        "status",
        "events",
        "submit",
        "status",
        "status",
    ]

    async def work(i, http, report):
        latest = None
        for k in range(requests // clients + (i < requests % clients)):
            kind = cycle[k % len(cycle)]
            if kind == "submit" or latest is None:
                latest = await _submit(http, report) or latest
            elif kind == "status":
                await _status(http, report, latest)
            else:
                await _listen(http, report, latest, hold)

    return asyncio.run(_run(url, clients, api_key, work))


def wait_until_idle(url: str, timeout: float = 600.0, api_key: str | None = None) -> float:
    """Wait until no job is queued or running; return the seconds waited (TimeoutError past timeout)."""
    headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
    t = time.monotonic()
    with httpx.Client(base_url=url, timeout=30, headers=headers) as http:
        while time.monotonic() - t < timeout:
            if http.get("/healthz").json()["active_jobs"] == 0:
                return time.monotonic() - t
            time.sleep(0.25)
    raise TimeoutError(f"jobs still active after {timeout} s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m support.loadtest", description=__doc__.split("\n\n")[0])
    p.add_argument("url", nargs="?", default="http://127.0.0.1:8000")
    p.add_argument("--clients", type=int, default=8)
    p.add_argument("--rounds", type=int, default=50, help="latency phase: submissions per client")
    p.add_argument("--burst", type=int, default=1000, help="burst phase: submissions in all")
    p.add_argument("--mixed", type=int, default=800, help="mixed phase: requests in all")
    p.add_argument("--api-key")
    a = p.parse_args(argv)
    out = {
        "latency": latency(a.url, a.clients, a.rounds, a.api_key).summary(),
        "burst": burst(a.url, a.burst, a.clients, a.api_key).summary(),
        "mixed": mixed(a.url, a.mixed, a.clients, api_key=a.api_key).summary(),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
