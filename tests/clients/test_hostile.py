"""Hostile input: property-based tests over the spec schema and the CLI options.

Whatever a client sends, the schema answers with a Spec that round-trips or with a ValidationError
whose one-line message names the field; the CLI answers with a run (exit 0 or 1, one JSON document)
or with exit code 2 and one line on stderr. Never a traceback, never another exception.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import math
import os
import tempfile
import typing

import pytest
from flexswim.clients.cli import build_parser, main, spec_options
from flexswim.fmu.model.schema import (
    MAX_A_STAR,
    MAX_HEAVE_OVER_CHORD,
    MAX_PANELS,
    MAX_SLOPE,
    Body,
    Drag,
    Fluid,
    FreeMotion,
    HeavePitchGait,
    Numerics,
    Spec,
    TowedMotion,
    WaveGait,
    format_validation_error,
)
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError

# Reproducible in CI (the same examples every run) and no example database in the working tree.
HOSTILE = settings(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
)

SECTIONS: dict[str, tuple[type[BaseModel], ...]] = {
    "gait": (WaveGait, HeavePitchGait),
    "body": (Body,),
    "fluid": (Fluid,),
    "drag": (Drag,),
    "motion": (FreeMotion, TowedMotion),
    "numerics": (Numerics,),
}
MODELS = [m for models in SECTIONS.values() for m in models]
UNION_TAGS = {"gait": {"wave", "heave_pitch"}, "motion": {"free", "towed"}}
FIELD_NAMES = sorted({*Spec.model_fields, *(n for m in MODELS for n in m.model_fields)})
WORDS = sorted({*FIELD_NAMES, "wave", "heave_pitch", "free", "towed", "midpoint", "centroid"})


# -- helpers -------------------------------------------------------------------------------------------
def escaped(text: str) -> str:
    """How a message shows text that is not printable (a newline in a key, a NUL): escaped, on one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def shown_location(loc: tuple) -> str:
    """The dotted path of an error location as a user wrote it: without the discriminator's tag."""
    parts = []
    for i, part in enumerate(loc):
        if isinstance(part, int):
            continue
        if i == 1 and loc[0] in UNION_TAGS and part in UNION_TAGS[loc[0]]:
            continue
        parts.append(str(part) or "''")  # an empty key shows as ''
    return escaped(".".join(parts))


def safe_repr(obj) -> str:
    try:
        return repr(obj)
    except ValueError:  # an integer of over 4300 digits inside
        return "<a document with an integer of over 4300 digits>"


def check_error(exc: ValidationError) -> str:
    msg = format_validation_error(exc)
    assert isinstance(msg, str) and msg.strip(), exc
    assert len(msg.splitlines()) == 1 and "\n" not in msg and "\r" not in msg, msg
    first = exc.errors()[0]
    where = shown_location(tuple(first["loc"]))
    if where:
        assert where in msg, (where, msg)
    return msg


def floats_in(obj) -> list[float]:
    if isinstance(obj, dict):
        return [x for v in obj.values() for x in floats_in(v)]
    if isinstance(obj, list):
        return [x for v in obj for x in floats_in(v)]
    return [obj] if isinstance(obj, float) else []


def check_spec(spec: Spec) -> None:
    text = spec.canonical_json()
    assert Spec.model_validate_json(text) == spec
    assert Spec.model_validate(json.loads(text)) == spec
    assert all(math.isfinite(x) for x in floats_in(spec.model_dump())), text


def validate(doc) -> Spec | ValidationError:
    """The schema's answer: a Spec or a ValidationError; any other exception fails the test."""
    try:
        spec = Spec.model_validate(doc)
    except ValidationError as exc:
        check_error(exc)
        event("rejected")
        return exc
    check_spec(spec)
    event("accepted")
    return spec


# -- strategies: JSON-like documents -------------------------------------------------------------------
keys = st.sampled_from(WORDS) | st.text(max_size=8)
special_numbers = st.sampled_from(
    [
        0,
        -0.0,
        1,
        -1,
        5e-324,
        -5e-324,
        1e-310,
        1e308,
        -1e308,
        2**63,
        10**400,
        -(10**400),
        0.5,
        0.99,
        4,
        400,
    ]
)
huge_ints = st.integers(4300, 4400).map(lambda n: 10**n)  # str() and repr() refuse these
numbers = (
    st.integers()
    | huge_ints
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.floats(min_value=-1e3, max_value=1e3)
    | special_numbers
)
scalars = st.none() | st.booleans() | numbers | st.text(max_size=10) | st.sampled_from(WORDS)
json_like = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=5),
    max_leaves=20,
)
spec_like = st.dictionaries(st.sampled_from(sorted(SECTIONS)) | keys, json_like, max_size=6)

BASES = [
    Spec().model_dump(mode="json"),
    Spec.model_validate({"gait": {"type": "heave_pitch"}, "motion": {"type": "towed"}}).model_dump(
        mode="json"
    ),
    {},
]


@st.composite
def mutated_specs(draw):
    """A valid spec with one to three values replaced, added or removed at random paths."""
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        node = doc
        while True:
            existing = sorted(node)
            key = draw(st.sampled_from(existing) | keys) if existing else draw(keys)
            child = node.get(key)
            if isinstance(child, dict) and draw(st.booleans()):
                node = child
                continue
            if key in node and draw(st.integers(0, 5)) == 0:
                del node[key]
            else:
                node[key] = draw(scalars | json_like)
            break
    return doc


# -- strategies: specs inside every field's bounds -----------------------------------------------------
def is_number(field) -> bool:
    ann = field.annotation  # float, int, or float | None (an Annotated float in an Optional)
    args = typing.get_args(ann)
    return ann in (int, float) or any(a in (int, float) or typing.get_args(a)[:1] == (float,) for a in args)


def bounds(field) -> tuple[float | None, bool, float | None, bool]:
    """(low, low excluded, high, high excluded) from a pydantic field's Ge/Gt/Le/Lt metadata."""
    lo = hi = None
    lo_open = hi_open = False
    for m in field.metadata:
        if getattr(m, "ge", None) is not None:
            lo, lo_open = m.ge, False
        if getattr(m, "gt", None) is not None:
            lo, lo_open = m.gt, True
        if getattr(m, "le", None) is not None:
            hi, hi_open = m.le, False
        if getattr(m, "lt", None) is not None:
            hi, hi_open = m.lt, True
    return lo, lo_open, hi, hi_open


def in_bounds(field) -> st.SearchStrategy:
    ann = field.annotation
    if typing.get_origin(ann) is typing.Literal:
        return st.sampled_from(typing.get_args(ann))
    if ann is bool:
        return st.booleans()
    lo, lo_open, hi, hi_open = bounds(field)
    if ann is int:
        return st.integers(lo + lo_open if lo is not None else None, hi - hi_open if hi is not None else None)
    values = st.floats(lo, hi, exclude_min=lo_open, exclude_max=hi_open, allow_nan=False)
    if type(None) in typing.get_args(ann):
        return st.none() | values
    return values


def section(model: type[BaseModel]) -> st.SearchStrategy:
    fields = {n: in_bounds(f) for n, f in model.model_fields.items()}
    # The variant that is not its union's default must name its type; every other field may be left out.
    required = {n: fields.pop(n) for n in ("type",) if n in fields and model in (HeavePitchGait, TowedMotion)}
    return st.fixed_dictionaries(required, optional=fields)


valid_docs = st.fixed_dictionaries(
    {},
    optional={name: st.one_of(*(section(m) for m in models)) for name, models in SECTIONS.items()},
)


def relative_violation(doc: dict) -> str | None:
    """The documented two-field bounds (A*, spine slope, heave/chord) of Spec._relative_bounds, and
    Numerics' rules between its fields: point shedding is the node lattice's, and the Richardson
    route extrapolates the panel method, at most MAX_PANELS / 2 panels."""
    default = Spec()  # for the fields the document leaves out
    numerics = doc.get("numerics", {})
    lattice = numerics.get("lattice", default.numerics.lattice)
    if numerics.get("shedding", default.numerics.shedding) == "point" and lattice == "quarter":
        return "shedding"
    if numerics.get("extrapolation", "none") == "richardson":
        if numerics.get("method", default.numerics.method) != "panel":
            return "extrapolation"
        if 2 * numerics.get("panels", default.numerics.panels) > MAX_PANELS:
            return "extrapolation"
    L = doc.get("body", {}).get("length", default.body.length)
    gait = doc.get("gait", {})
    if gait.get("type", "wave") == "wave":
        a = gait.get("amplitude", default.gait.amplitude)
        eps = gait.get("epsilon", default.gait.epsilon)
        lam = gait.get("wavelength") or L
        if a / L > MAX_A_STAR:
            return "A*"
        # the tail's largest |dy/ds| of y = 0.5 A (s/L + eps)/(1 + eps) sin(2 pi s/lambda - theta)
        slope = 0.5 * a / (1 + eps) * math.hypot(1 / L, (1 + eps) * 2 * math.pi / lam)
        if slope >= MAX_SLOPE * (1 - 1e-9):
            return "slope" if slope > MAX_SLOPE * (1 + 1e-9) else "edge"
        return None
    heave = gait.get("heave", HeavePitchGait.model_fields["heave"].default)
    return "heave" if heave / L > MAX_HEAVE_OVER_CHORD else None


# -- schema properties ---------------------------------------------------------------------------------
@settings(HOSTILE, max_examples=200)
@given(st.one_of(json_like, spec_like))
def test_any_json_document_gives_a_spec_or_a_validation_error_naming_the_field(doc):
    validate(doc)


@settings(HOSTILE, max_examples=200)
@given(mutated_specs())
def test_a_mutated_valid_spec_gives_a_spec_or_a_validation_error_naming_the_field(doc):
    note(safe_repr(doc))
    validate(doc)


@settings(HOSTILE, max_examples=200)
@given(valid_docs)
def test_values_inside_the_field_bounds_are_accepted_unless_a_relative_bound_rejects_them(doc):
    answer = validate(doc)
    expected = relative_violation(doc)
    note(f"relative bound: {expected}")
    if isinstance(answer, Spec):
        assert expected in (None, "edge"), doc
        return
    assert expected is not None, format_validation_error(answer)
    msg = format_validation_error(answer)
    if expected == "shedding":
        assert [e["loc"] for e in answer.errors()] == [("numerics",)], answer.errors()
        assert "numerics.shedding" in msg and "numerics.lattice" in msg, msg
        return
    if expected == "extrapolation":
        assert [e["loc"] for e in answer.errors()] == [("numerics",)], answer.errors()
        assert "numerics.extrapolation = 'richardson'" in msg, msg
        return
    assert all(e["loc"] == () for e in answer.errors()), answer.errors()
    assert "amplitude" in msg or "heave" in msg, msg


def test_every_number_field_has_bounds_the_strategies_read():
    # The bounded strategy reads the bounds from the models; a field without them would draw any float.
    for model in MODELS:
        for name, field in model.model_fields.items():
            if is_number(field):
                lo, _, hi, _ = bounds(field)
                assert lo is not None and hi is not None, (model.__name__, name)


# -- CLI: the options of `simulate` --------------------------------------------------------------------
def simulate_parser() -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["simulate"]


SKIPPED = {"-h", "--help", "--plot", "--spec"}  # help exits 0; --plot writes a PNG; --spec: own test
OPTIONS = {
    opt: action
    for action in simulate_parser()._actions
    for opt in action.option_strings
    if opt not in SKIPPED
}
FAST = [
    "--max-periods",
    "1",
    "--panels",
    "4",
    "--steps-per-period",
    "8",
    "--json",
]  # last wins: a run is short
assert set(spec_options()) <= set(OPTIONS) and {"--max-periods", "--panels", "--steps-per-period"} <= set(
    OPTIONS
)


def number_text() -> st.SearchStrategy:
    return (
        st.floats(allow_nan=True, allow_infinity=True).map(repr)
        | st.integers(-(10**6), 10**6).map(str)
        | st.sampled_from(["nan", "inf", "-inf", "1e400", "-1e400", "-0", "0", "-1", "1e-320", "0x10", "1_0"])
        | st.sampled_from(["", " ", "1 ", "abc", "9" * 5000, "true", "None", "--json", "-", "1,5", "½"])
        | st.text(max_size=6)
    )


def option_value(opt: str) -> st.SearchStrategy:
    action = OPTIONS[opt]
    if action.nargs == 0:  # a switch; "--json=x" and "--no-leading-edge-suction" included
        return st.just([opt]) | st.text(max_size=4).map(lambda v: [f"{opt}={v}"])
    values = number_text()
    if action.choices:
        values = st.sampled_from(sorted(action.choices)) | values
    return st.tuples(st.just(opt), values).map(list) | values.map(lambda v: [f"{opt}={v}"]) | st.just([opt])


def is_help(arg: str) -> bool:
    """-h, -hX, or an abbreviation of --help: argparse prints the help and exits 0 (not bad input)."""
    name = arg.split("=")[0]
    return arg.startswith("-h") or (len(name) >= 3 and "--help".startswith(name))


unknown_option = (
    st.text(alphabet="abcdefghijklmnopqrstuvwxyz-_0123456789", min_size=1, max_size=10).map(
        lambda s: "--" + s
    )
    | st.text(max_size=8)
    | st.text(max_size=8).map(lambda s: "-" + s)
)


def argv_parts(n: int) -> st.SearchStrategy:
    """Up to n real options (with hostile values) or unknown arguments, as lists of argv tokens."""
    part = st.sampled_from(sorted(OPTIONS)).flatmap(option_value) | unknown_option.map(lambda a: [a])
    return st.lists(part, max_size=n).filter(lambda parts: not any(is_help(a) for p in parts for a in p))


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse's own exits (only --help would give one here)
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def check_cli(argv: list[str]) -> tuple[int, str, str]:
    note(repr(argv))
    rc, out, err = run_cli(argv)
    note(f"rc={rc} stderr={err!r}")
    event(f"exit {rc}")
    if rc == 2:
        assert err.endswith("\n") and err.count("\n") == 1 and "\r" not in err, err
        assert err.strip().startswith("flexswim:") and "Traceback" not in err, err
        assert out == "", out
    else:  # a valid spec: it ran (1 = did not reach steady state in --max-periods), one JSON document
        assert rc in (0, 1), (rc, err)
        doc = json.loads(out)
        assert doc["spec"]["numerics"]["max_periods"] == 1
        assert rc == (0 if doc["converged"] else 1)
    return rc, out, err


@settings(HOSTILE, max_examples=150)
@given(argv_parts(6))
def test_random_simulate_options_exit_2_with_one_line_or_run(parts):
    check_cli(["simulate", *(a for p in parts for a in p), *FAST])


NUMERIC = {
    opt: field
    for opt, (_section, _name, field) in spec_options().items()
    if is_number(field) and any(b is not None for b in bounds(field)[::2])
}


def violates(value: float, field) -> bool:
    lo, lo_open, hi, hi_open = bounds(field)
    ok_lo = lo is None or (value > lo if lo_open else value >= lo)
    ok_hi = hi is None or (value < hi if hi_open else value <= hi)
    return not (ok_lo and ok_hi)


@st.composite
def out_of_range(draw):
    """(option, its value as argv text) with the value outside the field's bounds (or nan)."""
    opt = draw(st.sampled_from(sorted(NUMERIC)))
    field = NUMERIC[opt]
    lo, _lo_open, hi, _hi_open = bounds(field)
    below = (
        st.floats(max_value=lo) | st.sampled_from([-math.inf, math.nan, lo - 1]) if lo is not None else None
    )
    above = (
        st.floats(min_value=hi) | st.sampled_from([math.inf, hi + 1, 10.0 * hi]) if hi is not None else None
    )
    value = draw(
        st.one_of(*(s for s in (below, above) if s is not None)).filter(lambda v: violates(v, field))
    )
    if field.annotation is int and math.isfinite(value):
        value = math.floor(value) if lo is not None and value < lo else math.ceil(value)
        assert violates(value, field)
        return opt, str(value)
    return opt, repr(value)


@settings(HOSTILE, max_examples=150)
@given(out_of_range(), argv_parts(2))
def test_an_out_of_range_value_of_any_option_exits_2_with_one_line(case, others):
    # The bad value comes last (argparse: the last occurrence wins), so no example ever runs.
    opt, text = case
    rc, _out, err = check_cli(["simulate", *(a for p in others for a in p), opt, text])
    assert rc == 2, err
    section_, name, _field = spec_options()[opt]
    if "invalid spec" in err:  # every field error is listed, this option's among them
        assert f"{section_}.{name}" in err, err


@st.composite
def spec_files(draw):
    """A --spec FILE: a hostile document, bytes that are not UTF-8 or JSON, a folder, or no file at all."""
    kind = draw(st.sampled_from(["doc", "mutated", "bytes", "text", "folder", "missing"]))
    if kind in ("doc", "mutated"):
        doc = draw(st.one_of(json_like, spec_like) if kind == "doc" else mutated_specs())
        try:
            return kind, json.dumps(doc, allow_nan=True).encode()
        except ValueError:  # an integer of over 4300 digits: written out by hand
            return kind, b'{"body": {"length": 1' + b"0" * 5000 + b"}}"
    if kind == "bytes":
        return kind, draw(st.binary(max_size=20))
    if kind == "text":
        return kind, draw(st.text(max_size=20)).encode("utf-8", "surrogatepass")
    return kind, b""


@settings(HOSTILE, max_examples=150)
@given(spec_files(), argv_parts(4))
def test_a_hostile_spec_file_with_options_exits_2_with_one_line_or_runs(spec_file, parts):
    kind, content = spec_file
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "spec.json")
        if kind == "folder":
            os.mkdir(path)
        elif kind != "missing":
            with open(path, "wb") as fh:
                fh.write(content)
        check_cli(["simulate", "--spec", path, *(a for p in parts for a in p), *FAST])


# -- plain tests: deep nesting and the cases the properties found --------------------------------------
DEPTH = 10000
DEEP = [
    '{"gait": ' * DEPTH + "{}" + "}" * DEPTH,
    "[" * DEPTH + "]" * DEPTH,
    '{"gait": {"amplitude": ' + "[" * DEPTH + "]" * DEPTH + "}}",
]


@pytest.mark.parametrize("text", DEEP, ids=["objects", "lists", "lists-in-a-field"])
def test_a_deeply_nested_json_document_is_a_validation_error(text):
    with pytest.raises(ValidationError) as info:
        Spec.model_validate_json(text)
    check_error(info.value)


def test_a_deeply_nested_python_document_is_a_validation_error():
    doc: dict = {}
    node = doc
    for _ in range(DEPTH):
        node["gait"] = {}
        node = node["gait"]
    with pytest.raises(ValidationError) as info:
        Spec.model_validate(doc)
    assert "gait.gait" in check_error(info.value)
    nested: list = []
    for _ in range(DEPTH):
        nested = [nested]
    with pytest.raises(ValidationError) as info:
        Spec.model_validate({"body": {"length": nested}})
    assert "body.length" in check_error(info.value)


@pytest.mark.parametrize("text", DEEP, ids=["objects", "lists", "lists-in-a-field"])
def test_a_deeply_nested_spec_file_exits_2_with_one_line(tmp_path, text):
    path = tmp_path / "deep.json"
    path.write_text(text)
    rc, out, err = run_cli(["simulate", "--spec", str(path), *FAST])
    assert rc == 2 and out == "" and err.count("\n") == 1 and "spec" in err, err


@pytest.mark.parametrize(
    "doc, fragment",
    [
        ({"wave": 1}, "wave: Extra inputs"),  # a tag name as a key is a key, not the discriminator's tag
        ({"body": {"towed": 1}}, "body.towed"),
        ({"gait": {"type": "heave_pitch", "free": 1}}, "gait.free"),
        ({"body": {"a\nb": 1}}, "body.a\\nb"),  # a key with a line break: escaped, one line
        ({"gait": {"type": "a\u2028b"}}, "a\\u2028b"),
        ({"": 1}, "'': Extra inputs"),  # an empty key is named too
        ({"body": {"length": 10**5000}}, "body.length"),  # repr() refuses an int of over 4300 digits
    ],
)
def test_the_message_names_the_field_on_one_line(doc, fragment):
    with pytest.raises(ValidationError) as info:
        Spec.model_validate(doc)
    assert fragment in check_error(info.value)


@pytest.mark.parametrize(
    "content, argv, fragment",
    [
        (b"\xff\xfe\x00", [], "spec"),  # not UTF-8
        (b'{"gait": 5}', [], "gait"),
        (b'{"gait": [1]}', ["--amplitude", "0.1"], "gait"),
        (b'{"gait": "x"}', ["--gait", "wave"], "gait"),
        (b'{"numerics": 5}', ["--panels", "4"], "numerics"),
        (b'{"gait": {"type": "a\\nb"}}', ["--amplitude", "0.1"], "a\\nb"),
        (b'{"body": {"length": 1' + b"0" * 5000 + b"}}", [], "spec"),  # json: over 4300 digits
    ],
)
def test_a_bad_spec_file_exits_2_with_one_line(tmp_path, content, argv, fragment):
    path = tmp_path / "spec.json"
    path.write_bytes(content)
    rc, out, err = run_cli(["simulate", "--spec", str(path), *argv, *FAST])
    assert rc == 2 and out == "" and err.count("\n") == 1 and fragment in err, err


@pytest.mark.parametrize(
    "argv", [["--foo\nbar"], ["--spec", "a\nb"], ["--spec", "a\x00b"], ["--com", "a\nb"], ["x\r\ny"]]
)
def test_line_breaks_and_nul_in_arguments_give_one_line(argv):
    rc, out, err = run_cli(["simulate", *argv, *FAST])
    assert rc == 2 and out == "" and err.count("\n") == 1 and "\r" not in err, err
