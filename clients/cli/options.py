"""The spec options of the command line, generated from the one schema (flexswim.fmu.model.schema).

Each option is a schema field with dashes (``numerics.steps_per_period`` -> ``--steps-per-period``);
its help gives the field's description, unit, bounds and default. :func:`spec_from_args` merges a
``--spec FILE.json`` and the options into one validated :class:`Spec`.
"""

from __future__ import annotations

import argparse
import json
import sys
import typing
from pathlib import Path
from typing import Any

from flexswim.fmu.model.schema import (
    MAX_A_STAR,
    MAX_PANELS,
    MAX_SLOPE,
    Body,
    Drag,
    Fluid,
    HeavePitchGait,
    Numerics,
    Spec,
    WaveGait,
    spine_amplitude_limit,
)
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from .errors import UsageError

# Option -> (section, field). Sections and fields are the schema's; the option is the field name
# with dashes. Fields shared by both gaits (frequency) map to the same option.
_SECTIONS: list[tuple[str, type[BaseModel]]] = [
    ("gait", WaveGait),
    ("gait", HeavePitchGait),
    ("body", Body),
    ("fluid", Fluid),
    ("drag", Drag),
    ("numerics", Numerics),
]


def _describe(field: FieldInfo) -> str:
    """The help text of one option: description, [unit], (bounds), default."""
    extra = field.json_schema_extra or {}
    unit = extra.get("unit") if isinstance(extra, dict) else None
    bounds = []
    for m in field.metadata:
        for name, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
            if getattr(m, name, None) is not None:
                bounds.append(f"{sym} {getattr(m, name)}")
    parts = [field.description or ""]
    if unit and unit != "1":
        parts.append(f"[{unit}]")
    if bounds:
        parts.append(f"({', '.join(bounds)})")
    parts.append(f"default {'null' if field.default is None else field.default}")
    return " ".join(p for p in parts if p) + _joint_limit(field)


def _joint_limit(field: FieldInfo) -> str:
    """The limits of a field that depend on others (checked on the whole spec), in its help: the
    wave's amplitude, bounded by A* <= MAX_A_STAR and by the inextensible spine's slope, and the
    panels, halved by the Richardson route (whose finer lattice has twice as many)."""
    if field is Numerics.model_fields["panels"]:
        return f"; at most {MAX_PANELS // 2} with --extrapolation richardson"
    if field is not WaveGait.model_fields["amplitude"]:
        return ""
    L, eps = Body.model_fields["length"].default, WaveGait.model_fields["epsilon"].default
    return (
        f"; also A* = A/L <= {MAX_A_STAR} and A below the spine's limit (slope |dy/ds| < {MAX_SLOPE} at "
        f"the tail): {spine_amplitude_limit(L, L, eps):.4g} m at the default L, wavelength and epsilon"
    )


def spec_options() -> dict[str, tuple[str, str, FieldInfo]]:
    """{option: (section, field, FieldInfo)} for every schema field that is a plain value."""
    out: dict[str, tuple[str, str, FieldInfo]] = {}
    for section, model in _SECTIONS:
        for name, field in model.model_fields.items():
            if name == "type":
                continue
            opt = "--" + name.replace("_", "-")
            out.setdefault(opt, (section, name, field))
    return out


def add_spec_options(p: argparse.ArgumentParser) -> None:
    """Add --spec, --gait, --towed-speed and one option per schema field to the (sub)parser p."""
    g = p.add_argument_group("simulation spec (SI units; defaults: the paper's turbulent setup)")
    g.add_argument(
        "--spec",
        type=Path,
        help="JSON file with a (partial) spec, or a result document (simulate --json): its 'spec' "
        "member is used; options override it",
    )
    g.add_argument("--gait", choices=["wave", "heave_pitch"], help="gait type (default wave)")
    g.add_argument(
        "--towed-speed",
        type=float,
        metavar="U",
        help="tow at this speed [m/s] instead of swimming free; 0 holds the swimmer tethered: its "
        "result is a mean thrust [N/m], St and Re are undefined",
    )
    for opt, (_section, name, field) in spec_options().items():
        ann = field.annotation
        if ann is bool:
            g.add_argument(opt, action=argparse.BooleanOptionalAction, default=None, help=_describe(field))
            continue
        choices = typing.get_args(ann) if typing.get_origin(ann) is typing.Literal else None
        if choices:  # com, method, shedding: the schema's choices, listed in --help
            g.add_argument(opt, choices=list(choices), default=None, help=_describe(field))
            continue
        typ = int if ann is int else float
        g.add_argument(opt, type=typ, default=None, metavar=name.upper(), help=_describe(field))


def read_spec_file(path: Path) -> dict[str, Any]:
    """The (partial) spec of a spec file: its JSON object, or a result document's ``spec`` member
    (see :func:`unwrap_result`), with only spec sections at the top level; UsageError naming the
    file otherwise."""
    try:
        data = json.loads(Path(path).read_text())
    # ValueError: not JSON, not UTF-8, a NUL in the path, an integer over 4300 digits;
    # RecursionError: nested too deeply for the json module.
    except (OSError, ValueError, RecursionError) as exc:
        raise UsageError(f"--spec {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise UsageError(f"--spec {path}: expected a JSON object")
    return check_spec_keys(unwrap_result(data, path), f"--spec {path}")


# Keys by which a JSON object is recognised as a result document (what simulate --json prints).
_RESULT_KEYS = frozenset({"converged", "version", "St", "U", "periods"})


def is_result_document(data: dict[str, Any]) -> bool:
    """Whether a --spec document is a result (what simulate --json prints): a ``spec`` object beside
    result fields such as ``converged``."""
    return isinstance(data.get("spec"), dict) and bool(_RESULT_KEYS & data.keys())


def unwrap_result(data: dict[str, Any], path: Path | str) -> dict[str, Any]:
    """The spec in a --spec document: the document itself, or the ``spec`` member of a result
    document. A sweep's results.json (``cases`` and ``fit``) is a UsageError: it holds many specs."""
    if "cases" in data and "fit" in data:
        raise UsageError(
            f"--spec {path}: a sweep's results file (cases and fit), not a spec; give one case's spec"
        )
    return data["spec"] if is_result_document(data) else data


def check_spec_keys(data: dict[str, Any], where: str) -> dict[str, Any]:
    """data, if its top-level keys are all spec sections; else a UsageError naming the first
    unknown key and the allowed ones (before pydantic lists every problem at once)."""
    unknown = [k for k in data if k not in Spec.model_fields]
    if unknown:
        hint = " (a result document's spec is its 'spec' member)" if unknown[0] in _RESULT_KEYS else ""
        raise UsageError(
            f"{where}: unknown top-level key {unknown[0]!r}{hint}; a spec has only "
            f"{', '.join(Spec.model_fields)}"
        )
    return data


def spec_from_args(args: argparse.Namespace) -> Spec:
    """Merge --spec FILE and the options into one validated Spec.

    Raises UsageError for a spec file that cannot be read or is not a JSON object, or a gait option
    that does not apply to the gait type; pydantic's ValidationError for an invalid spec.
    """
    data: dict[str, Any] = read_spec_file(args.spec) if args.spec is not None else {}
    values = {name: getattr(args, name) for _section, name, _field in spec_options().values()}
    where = f"--spec {args.spec}" if args.spec is not None else "the spec"
    spec = apply_options(data, values, args.gait, args.towed_speed, where=where, dashes=True)
    if args.spec is not None and _was_result(args.spec):  # said once the spec is valid: errors stay one line
        print(f"flexswim: --spec {args.spec} is a result document: using its 'spec' member", file=sys.stderr)
    return spec


def apply_options(
    data: dict[str, Any],
    values: dict[str, Any],
    gait: str | None = None,
    towed_speed: float | None = None,
    where: str = "the spec",
    dashes: bool = False,
) -> Spec:
    """The Spec of ``data`` (a partial spec, as a spec file holds; changed in place) with the options
    ``values`` set: {name: value} by the schema's field names (``steps_per_period``: the options of
    :func:`spec_options` without their dashes), None meaning not given; ``gait`` the gait's type,
    ``towed_speed`` a towed motion. UsageError for a section of ``data`` that is not an object (named
    by ``where``) or an option that does not apply to the gait type (named --like-this with
    ``dashes``); pydantic's ValidationError for an invalid spec."""

    def section_of(key: str) -> dict:  # the spec file's section an option goes into
        sec = data.setdefault(key, {})
        if not isinstance(sec, dict):
            raise UsageError(f"{where}: {key!r} must be a JSON object, not {type(sec).__name__}")
        return sec

    if gait is not None:
        section_of("gait")["type"] = gait
    if towed_speed is not None:
        data["motion"] = {"type": "towed", "speed": towed_speed}
    gait_data = data.get("gait", {})
    gait_type = gait_data.get("type", "wave") if isinstance(gait_data, dict) else "wave"
    gait_fields = (WaveGait if gait_type == "wave" else HeavePitchGait).model_fields
    for opt, (section, name, _field) in spec_options().items():
        value = values.get(name)
        if value is None:
            continue
        if section == "gait" and name not in gait_fields:
            shown = opt if dashes else name
            raise UsageError(f"{shown} does not apply to gait type '{gait_type}'")
        section_of(section)[name] = value
    return Spec.model_validate(data)


def _was_result(path: Path) -> bool:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(data, dict) and is_result_document(data)


def spec_given(args: argparse.Namespace) -> list[str]:
    """The spec options (--spec, --gait, --towed-speed and the schema's) given on the command line."""
    opts = ["--spec", "--gait", "--towed-speed", *spec_options()]
    return [o for o in opts if getattr(args, o[2:].replace("-", "_"), None) is not None]
