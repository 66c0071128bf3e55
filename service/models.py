"""The job bodies of POST /v1/jobs and the job document, as pydantic models.

A body is one of four models, told apart by ``kind`` and, for a sweep, by whether it names a
``preset``, lists ``cases`` or gives a ``grid`` over a ``base`` spec (the CLI's sweep-file form); every
spec in it is flexswim.fmu's one :class:`Spec`. The OpenAPI
document's request and response schemas are generated from these models. The service's limits on
one job (settings.max_panels, max_steps_per_period, max_periods, max_cases) are checked by the same
models when :func:`validate_job` puts the settings in the validation context; without them (FastAPI
reading back a body already accepted) only the models' own bounds apply. A refused body's errors
name the field as the client wrote it (no union tags), the value and the allowed range or limit
(:func:`describe_errors`), in the client's words (null, not None; no pydantic class names).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from functools import cached_property
from typing import Annotated, Any, ClassVar, Literal

from flexswim.fmu import __version__
from flexswim.fmu.model.results import CaseResult
from flexswim.fmu.model.schema import Flag, Numerics, Spec, allowed_range, field_info, is_union_tag, one_line
from flexswim.fmu.studies.presets import PRESETS, grid_specs, preset_cases
from flexswim.fmu.studies.results import SweepResult
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    WrapValidator,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from .problems import clean_message, json_type, shown
from .settings import Settings
from .store import STATUSES

KINDS = ("simulation", "sweep")
# The limits a service puts on one case's numerics: (field, settings attribute, environment variable).
LIMITS = (
    ("panels", "max_panels", "FLEXSWIM_MAX_PANELS"),
    ("steps_per_period", "max_steps_per_period", "FLEXSWIM_MAX_STEPS_PER_PERIOD"),
    ("max_periods", "max_periods", "FLEXSWIM_MAX_PERIODS"),
)
# Error types of the refusals raised here; describe_errors words them from their context.
REFUSED, INVALID_SPEC = "flexswim_refused", "flexswim_spec"
# Pagination of GET /v1/jobs: a page of at most MAX_LIMIT jobs, an offset of at most the largest
# integer every JSON client holds exactly (JavaScript's Number.MAX_SAFE_INTEGER, and a float in the
# OpenAPI document): far below SQLite's 2^63 - 1, past which the store raised OverflowError (a 500).
MAX_LIMIT, MAX_OFFSET = 500, 2**53 - 1
# A grid key: the dotted path of a spec field or section ("gait.amplitude", "numerics", ...).
GRID_KEY = r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$"
GRID_KEY_RE = re.compile(GRID_KEY)
# What a sweep body names its cases by: exactly one of these.
SWEEP_FORMS = ("preset", "cases", "grid")
# The most problems one refused grid names (each bad value of a key is one problem).
MAX_PROBLEMS = 20


def _refusal(field: str, text: str, message: str) -> PydanticCustomError:
    """A refusal that describe_errors shows as '{where}.{field}: {text}', with ``message`` in the
    problem's per-field errors (``field`` is relative to where the error is raised; '' for there)."""
    return PydanticCustomError(REFUSED, "{text}", {"field": field, "text": text, "message": message})


def spec_problem(err: dict) -> tuple[str, str, str]:
    """(path, message, note) of one pydantic error of a Spec, in the words of the JSON the client
    wrote: the path without the union tags pydantic inserts (gait.amplitude, not gait.wave.amplitude;
    '' for a whole-spec check, whose message names its fields), no Python names in the message
    ("instance of WaveGait", "pick()", "Value error, "), and the note '(got value; allowed range)'."""
    loc = tuple(err["loc"])
    path = [str(p) or "''" for i, p in enumerate(loc) if not is_union_tag(loc, i)]
    value, ctx = err.get("input"), err.get("ctx") or {}
    if err["type"] == "union_tag_invalid":  # the "type" member names no variant
        path.append("type")
        value = value.get("type") if isinstance(value, dict) else value
        message = f"allowed {ctx.get('expected_tags', '').replace(chr(39), '')}"
    elif err["type"] in ("model_type", "model_attributes_type", "dict_type"):
        message = "expected an object"
    else:
        message = clean_message(err["msg"])
    extra = []
    if path and (isinstance(value, (int, float, str, bool)) or value is None) and err["type"] != "missing":
        extra.append(f"got {shown(value)}")
    rng = allowed_range(field_info(loc)) if path else None
    if rng:
        extra.append(f"allowed range {rng}")
    return ".".join(path), message, f" ({'; '.join(extra)})" if extra else ""


def _spec_refusal(problems: list[tuple[str, str, str]]) -> PydanticCustomError:
    """One error carrying every (field, message, note) of a refused spec (field relative to the
    place the error is raised at; describe_errors prefixes it)."""
    text = "; ".join(f"{f}: {m}{n}" if f else f"{m}{n}" for f, m, n in problems)
    return PydanticCustomError(INVALID_SPEC, "{text}", {"text": text, "problems": problems})


def _spec(value: Any, handler: Any) -> Spec:
    """A Spec, or one error at the spec's place naming each offending field (spec_problem)."""
    if not isinstance(value, (dict, Spec)):  # pydantic would say "instance of Spec": a Python word
        raise _refusal("", f"expected a spec object (got {json_type(value)})", "not an object")
    try:
        return handler(value)
    except ValidationError as exc:
        raise _spec_refusal([spec_problem(e) for e in exc.errors()]) from None


# A spec in a job body: the schema's Spec, its errors reported per spec (JSON schema: Spec's own).
SpecIn = Annotated[Spec, WrapValidator(_spec)]


def _lowest(name: str) -> int:
    return next(m.ge for m in Numerics.model_fields[name].metadata if getattr(m, "ge", None) is not None)


def _check_limits(job: _Job, spec: Spec, where: str, settings: Settings) -> None:
    for name, attr, env in LIMITS:
        value, limit = getattr(spec.numerics, name), getattr(settings, attr)
        if value > limit:
            raise _refusal(
                job.field_of(where, f"numerics.{name}"),
                f"got {value}; this service accepts {_lowest(name)} <= {name} <= {limit} ({env})",
                f"over the service's limit of {limit}",
            )


class _Job(BaseModel):
    """What every job body has: its cases as (where, study, spec), its normalised form, the limits."""

    model_config = ConfigDict(extra="forbid")
    tag: ClassVar[str]  # the discriminator's tag of this model
    what: ClassVar[str]  # how a message names this kind of body

    def specs(self) -> list[tuple[str, str | None, Spec]]:
        """(where, study, spec) per case; ``where`` names the spec in error messages."""
        raise NotImplementedError

    def normalised(self) -> dict:
        """The body with every default filled: what the job's key (:func:`job_key`) is computed from
        and what the runner runs."""
        raise NotImplementedError

    def field_of(self, where: str, path: str) -> str:
        """The body's field that set ``path`` (numerics.panels) of the spec at ``where``."""
        return f"{where}.{path}"

    @model_validator(mode="after")
    def _within_service_limits(self, info: ValidationInfo) -> _Job:
        settings = (info.context or {}).get("settings")
        if settings is not None:  # no context: a body accepted already, read back
            for where, _, spec in self.specs():
                _check_limits(self, spec, where, settings)
        return self


class SimulationJob(_Job):
    """One simulation to steady state (its result: a CaseResult)."""

    tag: ClassVar[str] = "simulation"
    what: ClassVar[str] = "a simulation job"
    kind: Literal["simulation"]
    spec: SpecIn = Field(default_factory=Spec, description="the simulation; defaults: the paper's setup")

    def specs(self) -> list[tuple[str, str | None, Spec]]:
        return [("spec", None, self.spec)]

    def normalised(self) -> dict:
        return {"kind": "simulation", "spec": self.spec.model_dump(mode="json")}


class PresetSweepJob(_Job):
    """A sweep over one of the named presets (the paper's studies; its result: a SweepResult)."""

    tag: ClassVar[str] = "preset"
    what: ClassVar[str] = "a preset sweep job"
    kind: Literal["sweep"]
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


class CasesSweepJob(_Job):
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
            raise _refusal(
                "",
                f"{len(cases)} cases; this service accepts 1 to {settings.max_cases} (FLEXSWIM_MAX_CASES)",
                f"over the service's limit of {settings.max_cases}",
            )
        return cases

    def specs(self) -> list[tuple[str, str | None, Spec]]:
        return [(f"cases.{i}", None, spec) for i, spec in enumerate(self.cases)]

    def normalised(self) -> dict:
        return _cases_body(self.cases)


def _cases_body(specs: list[Spec]) -> dict:
    return {
        "kind": "sweep",
        "preset": None,
        "quick": False,
        "cases": [{"study": None, "spec": spec.model_dump(mode="json")} for spec in specs],
    }


_MISSING = object()


def _get_path(data: Any, path: str) -> Any:
    """The value at a dotted path of nested objects; _MISSING where there is none."""
    for key in path.split("."):
        data = data.get(key, _MISSING) if isinstance(data, dict) else _MISSING
    return data


class GridSweepJob(_Job):
    """A sweep over every combination of the grid's values, each set into the base spec: the sweep
    file form {"base", "grid"} of ``flexswim sweep FILE.json``. The cases are made by the expansion
    the CLI's :func:`flexswim.fmu.studies.presets.load_sweep_file` uses (``presets.grid_specs``, the
    first grid key varying slowest), so the API and the CLI read a sweep file alike; the job is the
    same as the sweep of the cases listed (same normalised body, same key).

    Refused before anything is expanded: more combinations than max_cases (their count is a
    product), a key that is no dotted path, a key inside another key (which one would win?), an empty
    list of values, a key whose section the base holds as no object. A combination that is no valid
    spec is refused with the grid key (and the value's index) that set the offending field, else the
    base's field, or for a whole-spec check (A* = amplitude/length) the combination itself; every
    case is checked, and each distinct problem named once (at most MAX_PROBLEMS).
    """

    tag: ClassVar[str] = "grid"
    what: ClassVar[str] = "a grid sweep job"
    kind: Literal["sweep"]
    base: dict[str, Any] = Field(
        default_factory=dict, description="the spec every case starts from (a Spec; omitted: defaults)"
    )
    grid: dict[str, list[Any]] = Field(
        min_length=1,
        description='"section.field": [values, ...]; one case per combination (at most max_cases)',
        json_schema_extra={
            "propertyNames": {"pattern": GRID_KEY},
            "additionalProperties": {"type": "array", "items": {}, "minItems": 1},
        },
    )

    @model_validator(mode="before")
    @classmethod
    def _grid_shape(cls, body: Any, info: ValidationInfo) -> Any:
        # Counted and checked before any case is made: a grid of 10^20 combinations costs nothing.
        grid = body.get("grid") if isinstance(body, dict) else None
        if not isinstance(grid, dict):
            return body  # the field's own validation words it
        if not grid:
            raise _refusal("grid", 'expected at least one "section.field": [values]', "empty")
        for key, values in grid.items():
            if not isinstance(key, str) or not GRID_KEY_RE.fullmatch(key):
                raise _refusal(
                    f"grid.{key}",
                    "not a spec field path (section.field, e.g. gait.amplitude)",
                    "not a field path",
                )
            if not isinstance(values, list) or not values:
                raise _refusal(
                    f"grid.{key}", "expected a non-empty list of values", "expected a non-empty list"
                )
            outer = next((k for k in grid if key.startswith(k + ".")), None)
            if outer is not None:
                raise _refusal(
                    f"grid.{key}", f"inside grid key {outer}: give one of them", f"inside grid key {outer}"
                )
            base = body.get("base", {})
            parts = key.split(".")
            for i in range(1, len(parts)):
                inner = _get_path(base, ".".join(parts[:i])) if isinstance(base, dict) else _MISSING
                if inner is not _MISSING and not isinstance(inner, dict):
                    prefix = ".".join(parts[:i])
                    raise _refusal(
                        f"base.{prefix}",
                        f"is {shown(inner)}, not an object: grid key {key} cannot be set in it",
                        "not an object",
                    )
        settings = (info.context or {}).get("settings")
        count = math.prod(len(v) for v in grid.values())
        if settings is not None and count > settings.max_cases:
            raise _refusal(
                "grid",
                f"{count} combinations; this service accepts 1 to {settings.max_cases} (FLEXSWIM_MAX_CASES)",
                f"over the service's limit of {settings.max_cases}",
            )
        return body

    @cached_property
    def study_specs(self) -> list[tuple[str | None, Spec]]:
        """(None, spec) of every combination; a refusal naming the fields otherwise."""
        try:
            specs, labels = grid_specs({"base": self.base, "grid": self.grid})
        except ValueError as exc:  # a shape _grid_shape has not foreseen
            raise _refusal("grid", one_line(exc), "cannot be expanded") from None
        except RecursionError:  # copying a base nested a thousand deep
            raise _refusal("base", "nested too deeply", "nested too deeply") from None
        cases, problems = [], {}
        for i, (data, label) in enumerate(zip(specs, labels, strict=True)):
            try:
                cases.append((None, Spec.model_validate(data)))
            except ValidationError as exc:
                for e in exc.errors():
                    field, message, note = self._problem(e, i, label)
                    problems.setdefault((field, message), note)
        if problems:
            shown_problems = list(problems.items())[:MAX_PROBLEMS]
            raise _spec_refusal([(f, m, n) for (f, m), n in shown_problems])
        return cases

    def _indices(self, case: int) -> dict[str, int]:
        """The index into each grid key's values of the combination ``case`` (first key slowest)."""
        out = {}
        for key in reversed(list(self.grid)):
            case, out[key] = divmod(case, len(self.grid[key]))
        return out

    def _problem(self, err: dict, case: int, label: str) -> tuple[str, str, str]:
        """(field, message, note) of an error of combination ``case``, as spec_problem, in the body."""
        path, message, note = spec_problem(err)
        if not path:  # a whole-spec check: say which combination
            return "grid", f"{message} (in the combination {label})", ""
        return self.field_of(str(case), path), message, note

    def field_of(self, where: str, path: str) -> str:
        """grid.KEY.INDEX if a grid key set ``path`` in the combination numbered ``where`` (specs()
        names a grid's cases by their numbers), else base.PATH."""
        for key, index in self._indices(int(where)).items():
            if path == key or path.startswith(key + "."):
                return f"grid.{key}.{index}" + path.removeprefix(key)
        return f"base.{path}"

    def specs(self) -> list[tuple[str, str | None, Spec]]:
        return [(str(i), study, spec) for i, (study, spec) in enumerate(self.study_specs)]

    def normalised(self) -> dict:
        return _cases_body([spec for _, spec in self.study_specs])


MODELS = {m.tag: m for m in (SimulationJob, PresetSweepJob, CasesSweepJob, GridSweepJob)}


def _job_shape(body: Any) -> Any:
    """Refuse what is no job body at all, before a model is picked: not an object, a missing or
    unknown ``kind``, a sweep that names none or several of ``preset``, ``cases`` and ``grid``."""
    if isinstance(body, _Job):
        return body
    if not isinstance(body, dict):
        raise _refusal("body", "expected a JSON object", "not an object")
    allowed = f"allowed {', '.join(KINDS)}"
    if "kind" not in body:
        raise _refusal("kind", f"required; {allowed}", "required")
    kind = body["kind"]
    if kind not in KINDS:
        raise _refusal("kind", f"got {shown(kind)}; {allowed}", allowed)
    forms = [f for f in SWEEP_FORMS if f in body]
    if kind == "sweep" and not forms:
        raise _refusal("body", "a sweep names one of preset, cases or grid", "give preset, cases or grid")
    if kind == "sweep" and len(forms) > 1:
        raise _refusal(
            forms[1],
            f"a sweep names one of preset, cases or grid, not {' and '.join(forms)}",
            f"not with {forms[0]}",
        )
    return body


def _job_tag(body: Any) -> str:
    """The model a body is read as (after _job_shape): its kind, and for a sweep preset, cases or grid."""
    if isinstance(body, _Job):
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
    """The validated body with every default filled (see :meth:`_Job.normalised`)."""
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
        model = MODELS.get(loc[0]) if loc else None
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


# -- the job document --------------------------------------------------------------------------------
class JobDocument(BaseModel):
    """A job as GET /v1/jobs/{id} answers it (POST /v1/jobs adds ``deduplicated``). Times are ISO 8601
    in UTC with milliseconds."""

    id: str = Field(description="the job's id")
    kind: Literal[KINDS]  # type: ignore[valid-type]
    status: Literal[STATUSES]  # type: ignore[valid-type]
    progress: float = Field(ge=0.0, le=1.0, description="fraction done, 0 to 1 (1 once succeeded)")
    created_at: str = Field(description="when it was accepted")
    started_at: str | None = Field(description="when it started to run; null while queued")
    finished_at: str | None = Field(description="when it ended; null until then")
    result: CaseResult | SweepResult | None = Field(
        description="a simulation's CaseResult or a sweep's SweepResult once it has ended (a failed "
        "simulation's result says why); null before, and in listings"
    )
    error: str | None = Field(description="why it failed or was cancelled; null otherwise")
    converged: bool | None = Field(
        None,
        description="a simulation's result.converged once it has ended with a result (in listings too, "
        "where an unconverged run is visible without its result); null before, and for sweeps",
    )
    deduplicated: bool | None = Field(
        None,
        description="in the answer to a submission only: true if the body named a known job (no new run)",
    )


class JobList(BaseModel):
    """A page of jobs, newest first (without their results)."""

    items: list[JobDocument]
    total: int = Field(ge=0, description="jobs matching the filter, over all pages")
    limit: int = Field(ge=1, le=MAX_LIMIT, description="the page size asked for")
    offset: int = Field(ge=0, le=MAX_OFFSET, description="the jobs skipped")


def job_document(job: dict, with_result: bool = True) -> dict:
    """The JobDocument of a store row, as plain JSON (``with_result`` False: result null)."""
    doc = {k: job[k] for k in ("id", "kind", "status", "progress", "created_at", "started_at", "finished_at")}
    doc["result"] = job["result"] if with_result else None
    doc["error"] = job["error"]
    res = job["result"] if job["kind"] == "simulation" and isinstance(job["result"], dict) else {}
    doc["converged"] = res.get("converged") if isinstance(res.get("converged"), bool) else None
    return doc
