"""What every job body has (:class:`JobModel`, the base of the four body models): its cases as
(where, study, spec), its normalised form, and the check of each case against the service's limits
on one case's numerics (settings max_panels, max_steps_per_period, max_periods), which runs when
:func:`.models.validate_job` puts the settings in the validation context."""

from __future__ import annotations

from typing import Any, ClassVar

from flexswim.fmu.model.schema import Numerics, Spec
from pydantic import BaseModel, ConfigDict, ValidationInfo, model_validator

from .refusals import refusal
from .settings import Settings

# The limits a service puts on one case's numerics: (field, settings attribute, environment variable).
LIMITS = (
    ("panels", "max_panels", "FLEXSWIM_MAX_PANELS"),
    ("steps_per_period", "max_steps_per_period", "FLEXSWIM_MAX_STEPS_PER_PERIOD"),
    ("max_periods", "max_periods", "FLEXSWIM_MAX_PERIODS"),
)


def _lowest(name: str) -> int:
    return next(m.ge for m in Numerics.model_fields[name].metadata if getattr(m, "ge", None) is not None)


def _check_limits(job: JobModel, spec: Spec, where: str, settings: Settings) -> None:
    for name, attr, env in LIMITS:
        value, limit = getattr(spec.numerics, name), getattr(settings, attr)
        if value > limit:
            raise refusal(
                job.field_of(where, f"numerics.{name}"),
                f"got {value}; this service accepts {_lowest(name)} <= {name} <= {limit} ({env})",
                f"over the service's limit of {limit}",
            )


class JobModel(BaseModel):
    """What every job body has: its cases as (where, study, spec), its normalised form, the limits."""

    model_config = ConfigDict(extra="forbid")
    tag: ClassVar[str]  # the discriminator's tag of this model
    what: ClassVar[str]  # how a message names this kind of body

    def specs(self) -> list[tuple[str, str | None, Spec]]:
        """(where, study, spec) per case; ``where`` names the spec in error messages."""
        raise NotImplementedError

    def normalised(self) -> dict[str, Any]:
        """The body with every default filled: what the job's key (:func:`.models.job_key`) is
        computed from and what the runner runs."""
        raise NotImplementedError

    def field_of(self, where: str, path: str) -> str:
        """The body's field that set ``path`` (numerics.panels) of the spec at ``where``."""
        return f"{where}.{path}"

    @model_validator(mode="after")
    def _within_service_limits(self, info: ValidationInfo) -> JobModel:
        settings = (info.context or {}).get("settings")
        if settings is not None:  # no context: a body accepted already, read back
            for where, _, spec in self.specs():
                _check_limits(self, spec, where, settings)
        return self


def cases_body(specs: list[Spec]) -> dict[str, Any]:
    """The normalised body of a sweep of these cases (what a sweep of cases and a grid sweep run)."""
    return {
        "kind": "sweep",
        "preset": None,
        "quick": False,
        "cases": [{"study": None, "spec": spec.model_dump(mode="json")} for spec in specs],
    }
