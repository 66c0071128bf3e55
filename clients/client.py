"""A Python client of the flexswim REST service (httpx): :class:`Client` and :class:`AsyncClient`.

    from flexswim.clients.client import Client
    with Client("http://127.0.0.1:8000") as c:
        job = c.wait(c.submit_simulation({"gait": {"amplitude": 0.1}}).id)
        print(job.result["St"])

Errors from the service raise :class:`ServiceError` (status and detail of its problem+json body);
a service that cannot be reached raises httpx.TransportError (httpx.ConnectError, ...).

Typed results are the project's one result model: :attr:`Job.simulation` is a
flexswim.fmu.model.results.CaseResult, :attr:`Job.sweep` a :class:`SweepResult` (the model of
flexswim.fmu.studies.results with :meth:`SweepResult.constant`); keys beyond the declared fields
(the Dask ``worker``, say) are in their ``model_extra``.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import httpx
from flexswim.fmu.model.results import CaseResult
from flexswim.fmu.studies import results
from flexswim.fmu.studies.results import FitValue

__all__ = ["AsyncClient", "CaseResult", "Client", "FitValue", "Job", "ServiceError", "SweepResult"]

DEFAULT_URL = "http://127.0.0.1:8000"
FINISHED = ("succeeded", "failed", "cancelled")
# How often wait() polls the job when it does not follow the events stream [s].
POLL_INTERVAL = 0.25

Progress = Callable[[float, str], Any]


class ServiceError(Exception):
    """The service answered with an error: its HTTP status and the problem's detail."""

    def __init__(self, status: int, detail: str, problem: dict | None = None):
        super().__init__(f"{status}: {detail}")
        self.status, self.detail, self.problem = status, detail, problem or {}

    @property
    def errors(self) -> list[dict]:
        """The problem's per-field errors ({"field", "message"}), where it has them."""
        return list(self.problem.get("errors") or [])


class SweepResult(results.SweepResult):
    """A sweep's result (flexswim.fmu.studies.results.SweepResult) with its constants by name."""

    def constant(self, name: str) -> FitValue | None:
        """p, k0, k1, k2, k3, alpha_crossover (or another fitted quantity of the fit) as a FitValue;
        None where the sweep has no data for it or the fit has no such single quantity."""
        if name in results.Fit.model_fields:
            value = getattr(self.fit, name)
        else:  # quantities the fit functions add beyond the named constants are kept as extras
            value = (self.fit.model_extra or {}).get(name)
        if isinstance(value, dict):
            return FitValue.model_validate(value)
        return value if isinstance(value, FitValue) else None


@dataclass
class Job:
    """A job document of the service. ``result`` is the raw JSON; :attr:`simulation` and :attr:`sweep`
    give it as the pydantic result models (keys the service adds beyond the job's fields: ``extra``)."""

    id: str
    kind: str
    status: str
    progress: float = 0.0
    created_at: str | None = None
    started_at: str | None = None
    finished_at: str | None = None
    result: dict | None = None
    error: str | None = None
    deduplicated: bool | None = None
    extra: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_dict(cls, doc: dict) -> Job:
        names = {f.name for f in fields(cls)} - {"extra"}
        known = {k: v for k, v in doc.items() if k in names}
        return cls(**known, extra={k: v for k, v in doc.items() if k not in names})

    def to_dict(self) -> dict:
        doc = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        if doc["deduplicated"] is None:
            doc.pop("deduplicated")
        return doc | self.extra

    @property
    def finished(self) -> bool:
        return self.status in FINISHED

    @property
    def simulation(self) -> CaseResult:
        """The result of a simulation job as a CaseResult (ValueError if there is none; pydantic's
        ValidationError, a ValueError too, if the service's result does not fit the model)."""
        if self.kind != "simulation" or self.result is None:
            raise ValueError(f"job {self.id} ({self.kind}, {self.status}) has no simulation result")
        return CaseResult.model_validate(self.result)

    @property
    def sweep(self) -> SweepResult:
        """The result of a sweep job as a SweepResult (ValueError if there is none or it does not fit
        the model)."""
        if self.kind != "sweep" or self.result is None:
            raise ValueError(f"job {self.id} ({self.kind}, {self.status}) has no sweep result")
        return SweepResult.model_validate(self.result)


def _raise_for(r: httpx.Response) -> None:
    if r.is_success:
        return
    try:
        problem = r.json()
    except ValueError:
        problem = None
    if isinstance(problem, dict) and "detail" in problem:
        detail = problem["detail"]
        if not isinstance(detail, str):  # FastAPI's default shape, should one slip through
            detail = json.dumps(detail)
    else:
        problem, detail = None, (r.text.strip()[:200] or r.reason_phrase)
    raise ServiceError(r.status_code, detail, problem)


def _headers(api_key: str | None) -> dict:
    return {"Authorization": f"Bearer {api_key}"} if api_key else {}


def sweep_body(
    preset: str | None,
    cases: list[dict] | None,
    quick: bool,
    grid: dict | None = None,
    base: dict | None = None,
) -> dict:
    """The body of a sweep job: a preset (by name), a list of cases, or a grid over a base spec
    ({"gait.amplitude": [...], ...}: every combination, expanded by the service)."""
    if sum(x is not None for x in (preset, cases, grid)) != 1:
        raise ValueError("give exactly one of preset, cases and grid")
    if base is not None and grid is None:
        raise ValueError("base applies to a grid only")
    if quick and preset is None:
        raise ValueError("quick applies to a preset only")
    if preset is not None:
        return {"kind": "sweep", "preset": preset, "quick": quick}
    if grid is not None:
        return {"kind": "sweep", "base": base or {}, "grid": grid}
    return {"kind": "sweep", "cases": list(cases)}


def _list_params(status: str | None, limit: int, offset: int) -> dict:
    params: dict[str, Any] = {"limit": limit, "offset": offset}
    if status is not None:
        params["status"] = status
    return params


class _SSEParser:
    """Server-sent events, one line at a time: feed() answers (event, data) at the end of each."""

    def __init__(self):
        self.event, self.data = "message", []

    def feed(self, line: str) -> tuple[str, dict] | None:
        out = None
        if line == "":
            if self.data:
                out = (self.event, json.loads("\n".join(self.data)))
            self.event, self.data = "message", []
        elif not line.startswith(":"):
            name, _, value = line.partition(":")
            value = value.removeprefix(" ")
            if name == "event":
                self.event = value
            elif name == "data":
                self.data.append(value)
        return out


class Client:
    """Synchronous client. Use it as a context manager, or call close()."""

    def __init__(self, base_url: str = DEFAULT_URL, api_key: str | None = None, timeout: float = 30.0):
        self.base_url = base_url.rstrip("/")
        self._http = httpx.Client(base_url=self.base_url, headers=_headers(api_key), timeout=timeout)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _request(self, method: str, path: str, **kw) -> httpx.Response:
        r = self._http.request(method, path, **kw)
        _raise_for(r)
        return r

    def health(self) -> dict:
        return self._request("GET", "/healthz").json()

    def submit(self, body: dict) -> Job:
        return Job.from_dict(self._request("POST", "/v1/jobs", json=body).json())

    def submit_simulation(self, spec: dict | None = None) -> Job:
        return self.submit({"kind": "simulation", "spec": spec or {}})

    def submit_sweep(
        self,
        preset: str | None = None,
        cases: list[dict] | None = None,
        quick: bool = False,
        grid: dict | None = None,
        base: dict | None = None,
    ) -> Job:
        """A sweep job: exactly one of ``preset`` (with ``quick``), ``cases`` or ``grid`` (over ``base``)."""
        return self.submit(sweep_body(preset, cases, quick, grid, base))

    def get(self, job_id: str) -> Job:
        return Job.from_dict(self._request("GET", f"/v1/jobs/{job_id}").json())

    def list(self, status: str | None = None, limit: int = 50, offset: int = 0) -> list[Job]:
        doc = self._request("GET", "/v1/jobs", params=_list_params(status, limit, offset)).json()
        return [Job.from_dict(j) for j in doc["items"]]

    def cancel(self, job_id: str) -> Job:
        return Job.from_dict(self._request("POST", f"/v1/jobs/{job_id}/cancel").json())

    def delete(self, job_id: str) -> None:
        self._request("DELETE", f"/v1/jobs/{job_id}")

    def figures(self, job_id: str) -> list[str]:
        """Names of the job's figures (empty until it has succeeded)."""
        return self._request("GET", f"/v1/jobs/{job_id}/figures").json()["names"]

    def figure(self, job_id: str, name: str) -> bytes:
        """One figure as PNG bytes."""
        return self._request("GET", f"/v1/jobs/{job_id}/figures/{name}.png").content

    def timeseries(self, job_id: str, format: str = "csv") -> bytes:  # noqa: A002 - the route's name
        """A finished simulation's time series as file bytes: ``format`` csv or hdf5."""
        return self._request("GET", f"/v1/jobs/{job_id}/timeseries", params={"format": format}).content

    def events(self, job_id: str, timeout: float | None = None):
        """(event, {"id", "status", "progress"}) from the job's events stream, until it ends."""
        t = httpx.Timeout(self._http.timeout.connect, read=timeout) if timeout else httpx.Timeout(None)
        with self._http.stream("GET", f"/v1/jobs/{job_id}/events", timeout=t) as r:
            if not r.is_success:
                r.read()
                _raise_for(r)
            parser = _SSEParser()
            for line in r.iter_lines():
                out = parser.feed(line)
                if out is not None:
                    yield out

    def wait(
        self, job_id: str, timeout: float | None = None, progress: Progress | None = None, stream: bool = True
    ) -> Job:
        """The job once finished (any terminal status). progress(fraction, status) is called on each
        change. Follows the events stream (stream=True), falling back to polling; TimeoutError after
        timeout seconds."""
        t0 = time.monotonic()
        if stream:
            try:
                for _event, data in self.events(job_id, timeout=timeout):
                    if progress is not None:
                        progress(data["progress"], data["status"])
                    if data["status"] in FINISHED:
                        return self.get(job_id)
                    if timeout is not None and time.monotonic() - t0 > timeout:
                        break
            except (httpx.ReadTimeout, httpx.RemoteProtocolError):
                pass
            except ServiceError as exc:
                if exc.status != 404:
                    raise
                self.get(job_id)  # raises if the job is unknown; else a service without events: poll
        while True:
            job = self.get(job_id)
            if progress is not None:
                progress(job.progress, job.status)
            if job.finished:
                return job
            if timeout is not None and time.monotonic() - t0 > timeout:
                raise TimeoutError(f"job {job_id} still {job.status} after {timeout} s")
            time.sleep(POLL_INTERVAL)


class AsyncClient:
    """Asynchronous client with the methods of :class:`Client`. Use ``async with``, or aclose()."""

    def __init__(self, base_url: str = DEFAULT_URL, api_key: str | None = None, timeout: float = 30.0):
        self.base_url = base_url.rstrip("/")
        self._http = httpx.AsyncClient(base_url=self.base_url, headers=_headers(api_key), timeout=timeout)

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc) -> None:
        await self.aclose()

    async def _request(self, method: str, path: str, **kw) -> httpx.Response:
        r = await self._http.request(method, path, **kw)
        _raise_for(r)
        return r

    async def health(self) -> dict:
        return (await self._request("GET", "/healthz")).json()

    async def submit(self, body: dict) -> Job:
        return Job.from_dict((await self._request("POST", "/v1/jobs", json=body)).json())

    async def submit_simulation(self, spec: dict | None = None) -> Job:
        return await self.submit({"kind": "simulation", "spec": spec or {}})

    async def submit_sweep(
        self,
        preset: str | None = None,
        cases: list[dict] | None = None,
        quick: bool = False,
        grid: dict | None = None,
        base: dict | None = None,
    ) -> Job:
        """A sweep job: exactly one of ``preset`` (with ``quick``), ``cases`` or ``grid`` (over ``base``)."""
        return await self.submit(sweep_body(preset, cases, quick, grid, base))

    async def get(self, job_id: str) -> Job:
        return Job.from_dict((await self._request("GET", f"/v1/jobs/{job_id}")).json())

    async def list(self, status: str | None = None, limit: int = 50, offset: int = 0) -> list[Job]:
        doc = (await self._request("GET", "/v1/jobs", params=_list_params(status, limit, offset))).json()
        return [Job.from_dict(j) for j in doc["items"]]

    async def cancel(self, job_id: str) -> Job:
        return Job.from_dict((await self._request("POST", f"/v1/jobs/{job_id}/cancel")).json())

    async def delete(self, job_id: str) -> None:
        await self._request("DELETE", f"/v1/jobs/{job_id}")

    async def figures(self, job_id: str) -> list[str]:
        """Names of the job's figures (empty until it has succeeded)."""
        return (await self._request("GET", f"/v1/jobs/{job_id}/figures")).json()["names"]

    async def figure(self, job_id: str, name: str) -> bytes:
        """One figure as PNG bytes."""
        return (await self._request("GET", f"/v1/jobs/{job_id}/figures/{name}.png")).content

    async def timeseries(self, job_id: str, format: str = "csv") -> bytes:  # noqa: A002 - the route's name
        """A finished simulation's time series as file bytes: ``format`` csv or hdf5."""
        params = {"format": format}
        return (await self._request("GET", f"/v1/jobs/{job_id}/timeseries", params=params)).content

    async def events(self, job_id: str, timeout: float | None = None):
        """Async iterator of (event, data) from the job's events stream, until it ends."""
        t = httpx.Timeout(self._http.timeout.connect, read=timeout) if timeout else httpx.Timeout(None)
        async with self._http.stream("GET", f"/v1/jobs/{job_id}/events", timeout=t) as r:
            if not r.is_success:
                await r.aread()
                _raise_for(r)
            parser = _SSEParser()
            async for line in r.aiter_lines():
                out = parser.feed(line)
                if out is not None:
                    yield out

    async def wait(
        self, job_id: str, timeout: float | None = None, progress: Progress | None = None, stream: bool = True
    ) -> Job:
        """As :meth:`Client.wait`; progress may be a plain function or a coroutine function."""

        async def report(fraction: float, status: str) -> None:
            if progress is not None:
                out = progress(fraction, status)
                if asyncio.iscoroutine(out):
                    await out

        t0 = time.monotonic()
        if stream:
            try:
                async for _event, data in self.events(job_id, timeout=timeout):
                    await report(data["progress"], data["status"])
                    if data["status"] in FINISHED:
                        return await self.get(job_id)
                    if timeout is not None and time.monotonic() - t0 > timeout:
                        break
            except (httpx.ReadTimeout, httpx.RemoteProtocolError):
                pass
            except ServiceError as exc:
                if exc.status != 404:
                    raise
                await self.get(job_id)
        while True:
            job = await self.get(job_id)
            await report(job.progress, job.status)
            if job.finished:
                return job
            if timeout is not None and time.monotonic() - t0 > timeout:
                raise TimeoutError(f"job {job_id} still {job.status} after {timeout} s")
            await asyncio.sleep(POLL_INTERVAL)
