"""How a refused job body is worded: the pydantic errors the job models raise for what the service
refuses (:func:`refusal`) and for a spec that is no valid Spec (:func:`spec_refusal`, one error naming
every offending field of the spec, :func:`spec_problem`), in the words of the JSON the client wrote;
:func:`.models.describe_errors` turns them into the 422's detail and errors.
"""

from __future__ import annotations

from typing import Annotated, Any

from flexswim.fmu.model.schema import Spec, allowed_range, field_info, is_union_tag
from pydantic import ValidationError, ValidatorFunctionWrapHandler, WrapValidator
from pydantic_core import ErrorDetails, PydanticCustomError

from .problems import clean_message, json_type, shown

# Error types of the refusals raised here; describe_errors words them from their context.
REFUSED, INVALID_SPEC = "flexswim_refused", "flexswim_spec"
# (field, message, note) of one problem of a spec: "field: message (note)".
SpecProblem = tuple[str, str, str]


def refusal(field: str, text: str, message: str) -> PydanticCustomError:
    """A refusal that describe_errors shows as '{where}.{field}: {text}', with ``message`` in the
    problem's per-field errors (``field`` is relative to where the error is raised; '' for there)."""
    return PydanticCustomError(REFUSED, "{text}", {"field": field, "text": text, "message": message})


def spec_problem(err: ErrorDetails) -> SpecProblem:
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


def spec_refusal(problems: list[SpecProblem]) -> PydanticCustomError:
    """One error carrying every (field, message, note) of a refused spec (field relative to the
    place the error is raised at; describe_errors prefixes it)."""
    text = "; ".join(f"{f}: {m}{n}" if f else f"{m}{n}" for f, m, n in problems)
    return PydanticCustomError(INVALID_SPEC, "{text}", {"text": text, "problems": problems})


def _spec(value: Any, handler: ValidatorFunctionWrapHandler) -> Spec:
    """A Spec, or one error at the spec's place naming each offending field (spec_problem)."""
    if not isinstance(value, (dict, Spec)):  # pydantic would say "instance of Spec": a Python word
        raise refusal("", f"expected a spec object (got {json_type(value)})", "not an object")
    try:
        spec: Spec = handler(value)
    except ValidationError as exc:
        raise spec_refusal([spec_problem(e) for e in exc.errors()]) from None
    return spec


# A spec in a job body: the schema's Spec, its errors reported per spec (JSON schema: Spec's own).
SpecIn = Annotated[Spec, WrapValidator(_spec)]
