"""The job bodies of POST /v1/jobs, as pydantic models, and how a body is validated and named.

A body is one of four models, told apart by ``kind`` and, for a sweep, by whether it names a
``preset``, lists ``cases`` or gives a ``grid`` over a ``base`` spec (the CLI's sweep-file form:
:mod:`.grid`); every spec in it is flexswim.fmu's one :class:`Spec`. The OpenAPI document's request
schema is generated from these models (the job documents answered are in :mod:`.documents`). The
service's limits on one job (settings.max_panels, max_steps_per_period, max_periods, max_cases) are
checked by the same models when :func:`validate_job` puts the settings in the validation context;
without them (FastAPI reading back a body already accepted) only the models' own bounds apply. A
refused body's errors name the field as the client wrote it (no union tags), the value and the
allowed range or limit (:func:`describe_errors`, from the errors of :mod:`.refusals`), in the
client's words (null, not None; no pydantic class names).
"""

from __future__ import annotations

import hashlib
import json
from functools import cached_property
from typing import Annotated, Any, ClassVar, Literal

from flexswim.fmu import __version__
from flexswim.fmu.model.schema import Flag, Spec, one_line
from flexswim.fmu.studies.presets import PRESETS, preset_cases
from pydantic import (
    BeforeValidator,
    Discriminator,
    Field,
    Tag,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    field_validator,
)

from .grid import GridSweepJob
from .job_model import JobModel, cases_body
from .problems import clean_message, shown
from .refusals import INVALID_SPEC, REFUSED, SpecIn, refusal
from .rows import KINDS
from .settings import Settings

# What a sweep body names its cases by: exactly one of these.
SWEEP_FORMS = ("preset", "cases", "grid")


class SimulationJob(JobModel):
    """One simulation to steady state (its result: a CaseResult)."""

    tag: ClassVar[str] = "simulation"
    what: ClassVar[str] = "a simulation job"
    kind: Literal["simulation"]
    spec: SpecIn = Field(default_factory=Spec, description="the simulation; defaults: the paper's setup")
    animate: Flag = Field(
        False,
        description="also record the wake (4 frames per beat period) and draw its animation, a GIF at "
        "GET /v1/jobs/{id}/animation (some seconds more per job)",
    )

    def specs(self) -> list[tuple[str, str | None, Spec]]:
        return [("spec", None, self.spec)]

    def normalised(self) -> dict:
        # "animate" only when asked for: the bodies (and so the jobs they name) of before are unchanged.
        return {"kind": "simulation", "spec": self.spec.model_dump(mode="json")} | (
            {"animate": True} if self.animate else {}
        )


class PresetSweepJob(JobModel):
    """A sweep over one of the named presets (the paper's studies; its result: a SweepResult)."""

    tag: ClassVar[str] = "preset"
    what: ClassVar[str] = "a preset sweep job"
    kind: Literal["sweep"]
    # Literal of the tuple PRESETS: pydantic reads its values, mypy takes literals only.
    preset: Literal[PRESETS]  # type: ignore[valid-type]
    quick: Flag = Field(False, description="coarse numerics: for trying things, not for numbers")

    @cached_property
    def study_specs(self) -> list[tuple[str, Spec]]:
        """(study, spec) of every case of the preset."""
        return preset_cases(self.preset, quick=self.quick)

    def specs(self) -> list[tuple[str, str | None, Spec]]:
        return [("spec", study, spec) for study, spec in self.study_specs]

    def normalised(self) -> dict:
        return {
            "kind": "sweep",
            "preset": self.preset,
            "quick": self.quick,
            "cases": [
                {"study": study, "spec": spec.model_dump(mode="json")} for study, spec in self.study_specs
            ],
        }


class CasesSweepJob(JobModel):
    """A sweep over the cases it lists (its result: a SweepResult)."""

    tag: ClassVar[str] = "cases"
    what: ClassVar[str] = "a sweep job of cases"
    kind: Literal["sweep"]
    cases: list[SpecIn] = Field(min_length=1, description="the specs, one per case (at most max_cases)")

    @field_validator("cases", mode="before")
    @classmethod
    def _at_most_max_cases(cls, cases: Any, info: ValidationInfo) -> Any:
        # Counted before any spec is read: an oversized sweep costs nothing to refuse.
        settings = (info.context or {}).get("settings")
        if settings is not None and isinstance(cases, list) and len(cases) > settings.max_cases:
            raise refusal(
                "",
                f"{len(cases)} cases; this service accepts 1 to {settings.max_cases} (FLEXSWIM_MAX_CASES)",
                f"over the service's limit of {settings.max_cases}",
            )
        return cases

    def specs(self) -> list[tuple[str, str | None, Spec]]:
        return [(f"cases.{i}", None, spec) for i, spec in enumerate(self.cases)]

    def normalised(self) -> dict:
        return cases_body(self.cases)


MODELS = {m.tag: m for m in (SimulationJob, PresetSweepJob, CasesSweepJob, GridSweepJob)}


def _job_shape(body: Any) -> Any:
    """Refuse what is no job body at all, before a model is picked: not an object, a missing or
    unknown ``kind``, a sweep that names none or several of ``preset``, ``cases`` and ``grid``."""
    if isinstance(body, JobModel):
        return body
    if not isinstance(body, dict):
        raise refusal("body", "expected a JSON object", "not an object")
    allowed = f"allowed {', '.join(KINDS)}"
    if "kind" not in body:
        raise refusal("kind", f"required; {allowed}", "required")
    kind = body["kind"]
    if kind not in KINDS:
        raise refusal("kind", f"got {shown(kind)}; {allowed}", allowed)
    forms = [f for f in SWEEP_FORMS if f in body]
    if kind == "sweep" and not forms:
        raise refusal("body", "a sweep names one of preset, cases or grid", "give preset, cases or grid")
    if kind == "sweep" and len(forms) > 1:
        raise refusal(
            forms[1],
            f"a sweep names one of preset, cases or grid, not {' and '.join(forms)}",
            f"not with {forms[0]}",
        )
    return body


def _job_tag(body: Any) -> str:
    """The model a body is read as (after _job_shape): its kind, and for a sweep preset, cases or grid."""
    if isinstance(body, JobModel):
        return body.tag
    if body["kind"] == "simulation":
        return "simulation"
    return next(f for f in SWEEP_FORMS if f in body)


# The body of POST /v1/jobs: validated by JOB_BODY (validate_job), shown in the OpenAPI document.
JobBody = Annotated[
    Annotated[SimulationJob, Tag("simulation")]
    | Annotated[PresetSweepJob, Tag("preset")]
    | Annotated[CasesSweepJob, Tag("cases")]
    | Annotated[GridSweepJob, Tag("grid")],
    Discriminator(_job_tag),
    BeforeValidator(_job_shape),
]
Job = SimulationJob | PresetSweepJob | CasesSweepJob | GridSweepJob
JOB_BODY: TypeAdapter[Job] = TypeAdapter(JobBody)


def validate_job(doc: Any, settings: Settings | None = None) -> Job:
    """The job a decoded JSON body asks for, checked by the models and against the service's limits
    (``settings``; default: from the environment). Raises pydantic.ValidationError (describe_errors)."""
    return JOB_BODY.validate_python(doc, context={"settings": settings or Settings()})


def normalise_body(doc: Any, settings: Settings | None = None) -> dict:
    """The validated body with every default filled (see :meth:`.job_model.JobModel.normalised`)."""
    return validate_job(doc, settings).normalised()


def job_key(body: dict) -> str:
    """Content hash of a normalised job body and the model version: the job's identity."""
    canonical = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(f"{__version__}\n{canonical}".encode()).hexdigest()


def describe_errors(exc: ValidationError) -> tuple[str, list[dict]]:
    """(detail, errors) of a body validate_job refused: the detail on one line, 'field: what is wrong
    (got value; allowed range)' per problem joined by '; '; errors one {"field", "message"} each.
    Fields are dotted paths into the body as the client wrote it (spec.numerics.panels,
    cases.1.gait.amplitude, grid.gait.amplitude.0), spelt the same in both."""
    parts, errors = [], []

    def add(field: str, message: str, note: str = "") -> None:
        parts.append(f"{field}: {message}{note}")
        errors.append({"field": field, "message": message})

    for e in exc.errors():
        loc, ctx = e["loc"], e.get("ctx") or {}
        model = MODELS.get(loc[0]) if loc and isinstance(loc[0], str) else None
        where = ".".join(str(p) for p in (loc[1:] if model else loc))  # the model's tag is no field
        if e["type"] == INVALID_SPEC:
            for field, message, note in ctx["problems"]:
                add(".".join(p for p in (where, field) if p) or "body", message, note)
        elif e["type"] == REFUSED:
            field = ".".join(p for p in (where, ctx["field"]) if p) or "body"
            parts.append(f"{field}: {ctx['text']}")
            errors.append({"field": field, "message": ctx["message"]})
        elif e["type"] == "extra_forbidden" and model is not None:
            allowed = ", ".join(sorted(model.model_fields))
            add(where, f"not a field of {model.what} (allowed {allowed})")
        else:
            value = e.get("input")
            got = f" (got {shown(value)})" if isinstance(value, (str, int, float, bool)) else ""
            message = (
                "expected an object" if e["type"] in ("dict_type", "model_type") else clean_message(e["msg"])
            )
            add(where or "body", message, got)
    return one_line("; ".join(parts)), errors
