"""The grid sweep body: a sweep over every combination of the grid's values, each set into a base
spec (the sweep file form {"base", "grid"} of ``flexswim sweep FILE.json``), checked before anything
is expanded and refused with the grid key (and the value's index) that set an offending field."""

from __future__ import annotations

import math
import re
from functools import cached_property
from typing import Any, ClassVar, Literal

from flexswim.fmu.model.schema import Spec, one_line
from flexswim.fmu.studies.presets import grid_specs
from pydantic import Field, ValidationError, ValidationInfo, model_validator
from pydantic_core import ErrorDetails

from .job_model import JobModel, cases_body
from .problems import shown
from .refusals import SpecProblem, refusal, spec_problem, spec_refusal

# A grid key: the dotted path of a spec field or section ("gait.amplitude", "numerics", ...).
GRID_KEY = r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$"
GRID_KEY_RE = re.compile(GRID_KEY)
# The most problems one refused grid names (each bad value of a key is one problem).
MAX_PROBLEMS = 20

_MISSING = object()


def _get_path(data: Any, path: str) -> Any:
    """The value at a dotted path of nested objects; _MISSING where there is none."""
    for key in path.split("."):
        data = data.get(key, _MISSING) if isinstance(data, dict) else _MISSING
    return data


class GridSweepJob(JobModel):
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
            raise refusal("grid", 'expected at least one "section.field": [values]', "empty")
        for key, values in grid.items():
            if not isinstance(key, str) or not GRID_KEY_RE.fullmatch(key):
                raise refusal(
                    f"grid.{key}",
                    "not a spec field path (section.field, e.g. gait.amplitude)",
                    "not a field path",
                )
            if not isinstance(values, list) or not values:
                raise refusal(
                    f"grid.{key}", "expected a non-empty list of values", "expected a non-empty list"
                )
            outer = next((k for k in grid if key.startswith(k + ".")), None)
            if outer is not None:
                raise refusal(
                    f"grid.{key}", f"inside grid key {outer}: give one of them", f"inside grid key {outer}"
                )
            base = body.get("base", {})
            parts = key.split(".")
            for i in range(1, len(parts)):
                inner = _get_path(base, ".".join(parts[:i])) if isinstance(base, dict) else _MISSING
                if inner is not _MISSING and not isinstance(inner, dict):
                    prefix = ".".join(parts[:i])
                    raise refusal(
                        f"base.{prefix}",
                        f"is {shown(inner)}, not an object: grid key {key} cannot be set in it",
                        "not an object",
                    )
        settings = (info.context or {}).get("settings")
        count = math.prod(len(v) for v in grid.values())
        if settings is not None and count > settings.max_cases:
            raise refusal(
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
            raise refusal("grid", one_line(exc), "cannot be expanded") from None
        except RecursionError:  # copying a base nested a thousand deep
            raise refusal("base", "nested too deeply", "nested too deeply") from None
        cases: list[tuple[str | None, Spec]] = []
        problems: dict[tuple[str, str], str] = {}  # (field, message) -> note: each problem once
        for i, (data, label) in enumerate(zip(specs, labels, strict=True)):
            try:
                cases.append((None, Spec.model_validate(data)))
            except ValidationError as exc:
                for e in exc.errors():
                    field, message, note = self._problem(e, i, label)
                    problems.setdefault((field, message), note)
        if problems:
            shown_problems = list(problems.items())[:MAX_PROBLEMS]
            raise spec_refusal([(f, m, n) for (f, m), n in shown_problems])
        return cases

    def _indices(self, case: int) -> dict[str, int]:
        """The index into each grid key's values of the combination ``case`` (first key slowest)."""
        out = {}
        for key in reversed(list(self.grid)):
            case, out[key] = divmod(case, len(self.grid[key]))
        return out

    def _problem(self, err: ErrorDetails, case: int, label: str) -> SpecProblem:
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
        return cases_body([spec for _, spec in self.study_specs])
