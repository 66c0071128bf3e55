"""Service settings, from the environment (prefix FLEXSWIM_) with safe local defaults."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


def is_loopback(host: str) -> bool:
    """True for 'localhost' and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Where the service listens, where it keeps its jobs and where it runs them."""

    model_config = SettingsConfigDict(env_prefix="FLEXSWIM_")

    host: str = Field("127.0.0.1", description="address to bind (loopback unless api_keys are set)")
    port: int = Field(8000, ge=0, le=65535)
    db: Path = Field(Path("flexswim-jobs.sqlite3"), description="SQLite job store (the source of truth)")
    workers: int = Field(default_factory=lambda: os.cpu_count() or 1, ge=1, description="embedded workers")
    scheduler: str | None = Field(None, description="Dask scheduler address; None: embedded LocalCluster")
    scheduler_file: Path | None = Field(
        None,
        description="JSON file a Dask scheduler wrote (dask scheduler --scheduler-file); not with scheduler",
    )
    runner: Literal["process", "inline"] = Field(
        "process",
        description="where jobs are run from: 'process', a child process of the API process (the API "
        "process only accepts, stores and reads jobs, and stays responsive while jobs run); 'inline', "
        "threads of the API process itself (one process, as in tests that look inside the runner)",
    )
    max_queued: int = Field(1000, ge=1, description="queued + running jobs before 503")
    max_body_bytes: int = Field(1_000_000, ge=1, description="request bodies above this get 413")
    max_attempts: int = Field(
        3,
        ge=1,
        description="claims of one job (a takeover after its server died included) before a job that was "
        "running when its server died is failed instead of run again",
    )
    # Several servers may share one store: each job is run by the server holding its lease (see
    # flexswim.service.store). The holder renews its leases every lease/3 s (the heartbeat, which also
    # claims jobs left without a live lease); a server that stops heartbeating loses its jobs to another
    # server within lease + lease/3 s (within lease/3 s if it is known dead on the same host). Short
    # leases take over sooner; long ones survive longer stalls of the store or the process. A stall
    # longer than the lease lets another server take the job and rerun it: only the lease holder writes
    # a result, so the stalled server's is dropped, and it stops the job at its next heartbeat.
    lease: float = Field(
        30.0,
        ge=3.0,
        le=3600.0,
        description="job lease [s]: renewed every lease/3 s by the server that runs the job; a job whose "
        "lease has expired (its server stopped heartbeating) is taken over and rerun by another server",
    )
    # Limits on what one job may ask for, so that no accepted job can exhaust the machine. A spec over
    # a limit gets 422 naming the field and the limit; the schema's own bounds still apply below them.
    max_panels: int = Field(200, ge=4, description="largest numerics.panels accepted")
    max_steps_per_period: int = Field(400, ge=8, description="largest numerics.steps_per_period accepted")
    max_periods: int = Field(5000, ge=1, description="largest numerics.max_periods accepted")
    max_cases: int = Field(2000, ge=1, description="most cases in one sweep")
    case_time_limit: float = Field(
        3600.0, gt=0, description="wall time one case may run [s]; then it ends with converged false"
    )
    # What runs a case and what fits a sweep, as "module:function" (workers must be able to import it).
    # The defaults are the model's; the fault tests put faulty ones here.
    task: str = Field("flexswim.service.tasks:run_case_task", description="case function (fault injection)")
    fit: str = Field(
        "flexswim.fmu.studies.fits:fit_cases", description="sweep fit function (fault injection)"
    )
    # Comma-separated in the environment (FLEXSWIM_API_KEYS=k1,k2); empty: no authentication.
    api_keys: Annotated[list[str], NoDecode] = Field(default_factory=list)
    allow_public: bool = Field(False, description="allow a non-loopback host without api_keys")

    @field_validator("api_keys", mode="before")
    @classmethod
    def _split_keys(cls, v: object) -> object:
        if isinstance(v, str):
            return [k.strip() for k in v.split(",") if k.strip()]
        return v

    @model_validator(mode="after")
    def _one_scheduler(self) -> Settings:
        if self.scheduler and self.scheduler_file:
            raise ValueError(
                f"scheduler {self.scheduler!r} and scheduler_file {str(self.scheduler_file)!r}: "
                "give one of them, not both"
            )
        return self

    @model_validator(mode="after")
    def _refuse_open_bind(self) -> Settings:
        if not is_loopback(self.host) and not self.api_keys and not self.allow_public:
            raise ValueError(
                f"host {self.host!r} is not a loopback address: set api_keys (FLEXSWIM_API_KEYS) "
                "or allow_public=True (FLEXSWIM_ALLOW_PUBLIC=1) to serve it without authentication"
            )
        return self
