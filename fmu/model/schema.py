"""The one parameter schema of a flexswim simulation (SI units).

Every field is defaulted to the paper's turbulent-regime setup (L = 1 m, M = 100 kg/m, f = 1 Hz,
A* = 0.2, no parasitic drag). The REST bodies, the FMU's model description and the CLI options are
generated from these models; nothing re-declares them.

Bounds that involve two fields (A* = amplitude / length, heave / chord) are checked on the whole
spec by :class:`Spec`. Every error names the field, the value and the allowed range.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    field_validator,
    model_validator,
)

MAX_A_STAR = 0.5
MAX_HEAVE_OVER_CHORD = 0.5
MAX_SLOPE = 0.99  # |dy/ds| of the wave; x' = -sqrt(1 - y'^2) must stay real and non-degenerate
INPUTS = ("amplitude", "frequency", "cp", "alpha")  # what may change during a run (Spec.with_inputs)


def _slope_per_amplitude(length: float, wavelength: float, epsilon: float) -> float:
    """The travelling wave's largest spine slope |dy/ds| (reached at the tail) per metre of amplitude."""
    return 0.5 / (1 + epsilon) * math.hypot(1 / length, (1 + epsilon) * 2 * math.pi / wavelength)


def spine_amplitude_limit(length: float, wavelength: float, epsilon: float) -> float:
    """The amplitude A (m, peak to peak) at which the travelling wave's spine slope |dy/ds| reaches
    MAX_SLOPE at the tail: an inextensible spine needs A below it (and A <= MAX_A_STAR L)."""
    return MAX_SLOPE / _slope_per_amplitude(length, wavelength, epsilon)


class _Model(BaseModel):
    # Strict floats refuse booleans and strings; ints are still accepted where a float is asked.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)


def _number(x: object) -> object:
    # pydantic's lax mode would read true as 1.0 and "1.5" as 1.5; a physical quantity is a number.
    if isinstance(x, bool):
        raise ValueError("must be a number, not a boolean")
    if isinstance(x, (str, bytes)):
        raise ValueError("must be a number, not a string")
    return x


def _flag(x: object) -> object:
    # and lax mode would read 0, 1, "yes" and "off" as booleans: a switch is true or false.
    if not isinstance(x, bool):
        raise ValueError("must be true or false")
    return x


Real = Annotated[float, BeforeValidator(_number)]
Flag = Annotated[bool, BeforeValidator(_flag)]

# A variant that is not its union's default must name its "type": without it an object is read as the
# default variant. Saying so in the JSON schema keeps the unions' "oneOf" exclusive ({} is one variant).
_TYPE_REQUIRED = ConfigDict(json_schema_extra={"required": ["type"]})


class WaveGait(_Model):
    """Travelling wave y(s,t) = 0.5 A (s/L + eps)/(1 + eps) sin(2 pi s / lambda - theta(t))."""

    type: Literal["wave"] = "wave"
    amplitude: Real = Field(
        0.2,
        ge=0.0,
        le=5.0,
        description="tail-beat amplitude A, peak to peak",
        json_schema_extra={"unit": "m"},
    )
    frequency: Real = Field(
        1.0, gt=0.0, le=100.0, description="beat frequency f", json_schema_extra={"unit": "Hz"}
    )
    wavelength: Real | None = Field(
        None,
        gt=0.0,
        le=100.0,
        description="wavelength lambda; null means one body length",
        json_schema_extra={"unit": "m"},
    )
    epsilon: Real = Field(
        0.25,
        ge=0.0,
        le=10.0,
        description="head amplitude offset eps of the envelope",
        json_schema_extra={"unit": "1"},
    )


class HeavePitchGait(_Model):
    """Rigid flat plate: h(t) = h0 sin(omega t), pitch(t) = p0 sin(omega t + phase), nose-up positive."""

    model_config = _TYPE_REQUIRED
    type: Literal["heave_pitch"] = "heave_pitch"
    heave: Real = Field(
        0.01,
        ge=0.0,
        le=5.0,
        description="heave amplitude h0 of the pivot",
        json_schema_extra={"unit": "m"},
    )
    pitch: Real = Field(
        0.0,
        ge=0.0,
        le=30.0,
        description="pitch amplitude p0, nose-up positive",
        json_schema_extra={"unit": "deg"},
    )
    phase: Real = Field(
        90.0,
        ge=-360.0,
        le=360.0,
        description="phase by which pitch leads heave",
        json_schema_extra={"unit": "deg"},
    )
    pivot: Real = Field(
        0.25,
        ge=0.0,
        le=1.0,
        description="pivot position, fraction of chord from the leading edge",
        json_schema_extra={"unit": "1"},
    )
    frequency: Real = Field(
        1.0,
        gt=0.0,
        le=100.0,
        description="oscillation frequency f",
        json_schema_extra={"unit": "Hz"},
    )


def _tag(default: str):
    # A body without "type" means the default variant (the paper's wave, free swimming).
    def pick(v: object) -> str:
        tag = v.get("type", default) if isinstance(v, dict) else getattr(v, "type", default)
        # A tag that is not a string (a 5000-digit integer, say) is named by its type: pydantic would
        # otherwise fail while printing it in the error message.
        return tag if isinstance(tag, str) else f"<{type(tag).__name__}, not a string>"

    return Discriminator(pick)


Gait = Annotated[
    Annotated[WaveGait, Tag("wave")] | Annotated[HeavePitchGait, Tag("heave_pitch")], _tag("wave")
]


class Body(_Model):
    length: Real = Field(
        1.0,
        gt=0.0,
        le=100.0,
        description="body length L (chord of a plate)",
        json_schema_extra={"unit": "m"},
    )
    mass: Real = Field(
        100.0,
        gt=0.0,
        le=1e7,
        description="mass per unit span M",
        json_schema_extra={"unit": "kg/m"},
    )
    com: Literal["centroid", "midpoint"] = Field(
        "centroid",
        description="reference point moved by Newton's law: centroid (the true centre of mass of the "
        "uniform body, shape relative to it) or midpoint (the spine point s = L/2: drops the momentum of "
        "the deformation relative to that point; a non-default comparison)",
    )


class Fluid(_Model):
    density: Real = Field(
        1000.0, gt=0.0, le=1e5, description="fluid density rho", json_schema_extra={"unit": "kg/m3"}
    )
    viscosity: Real = Field(
        1e-6,
        gt=0.0,
        le=1.0,
        description="kinematic viscosity nu",
        json_schema_extra={"unit": "m2/s"},
    )


class Drag(_Model):
    cp: Real = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="pressure drag coefficient C_P",
        json_schema_extra={"unit": "1"},
    )
    alpha: Real = Field(
        0.0,
        ge=0.0,
        le=100.0,
        description="skin-friction factor (1 = Blasius plate)",
        json_schema_extra={"unit": "1"},
    )


class FreeMotion(_Model):
    type: Literal["free"] = "free"


class TowedMotion(_Model):
    model_config = _TYPE_REQUIRED
    type: Literal["towed"] = "towed"
    speed: Real = Field(
        1.0,
        ge=0.0,
        le=1000.0,
        description="prescribed forward speed of the reference point",
        json_schema_extra={"unit": "m/s"},
    )


Motion = Annotated[Annotated[FreeMotion, Tag("free")] | Annotated[TowedMotion, Tag("towed")], _tag("free")]


MAX_PANELS = 400  # numerics.panels (also the Richardson route's finer lattice)


class Numerics(_Model):
    panels: int = Field(20, ge=4, le=MAX_PANELS, description="number of doublet panels on the spine")
    steps_per_period: int = Field(
        40, ge=8, le=2000, description="time steps per beat period (dt = T / steps_per_period)"
    )
    wake_cutoff: Real = Field(
        10.0,
        gt=0.0,
        le=1e4,
        description="wake vortices more than this many body lengths behind the tail are frozen",
        json_schema_extra={"unit": "1"},
    )
    max_periods: int = Field(500, ge=1, le=100000, description="longest run, in beat periods")
    tolerance: Real = Field(
        1e-3,
        gt=0.0,
        le=1.0,
        description="relative change of period-mean speed that counts as steady",
    )
    leading_edge_suction: Flag = Field(
        False, description="add the leading-edge suction force (not in the paper's force)"
    )
    vortex_core: Real = Field(
        0.02,
        gt=0.0,
        le=1.0,
        description="Krasny desingularisation radius of wake vortices, in body lengths",
        json_schema_extra={"unit": "1"},
    )
    method: Literal["panel", "linear"] = Field(
        "panel",
        description="panel: the time-stepping panel method; linear: small-amplitude linear theory "
        "(same result fields, in milliseconds)",
    )
    lattice: Literal["quarter", "node"] = Field(
        "quarter",
        description="body lattice: quarter (lumped vortices at the quarter points of N equal elements, "
        "collocation at their three-quarter points, the wake continuing the lattice: second order in 1/N) "
        "or node (the previous default: doublet panels as node vortices, midpoint collocation, shedding "
        "by numerics.shedding: first order in 1/N; the paper's scheme with shedding = point)",
    )
    shedding: Literal["segment", "point"] = Field(
        "segment",
        description="Kutta shedding scheme of the node lattice: segment (a lattice-consistent shed segment) "
        "or point (the paper's: one point vortex per step, placed as the classic unsteady panel method "
        "does); the quarter lattice sheds into its own wake lattice",
    )

    extrapolation: Literal["none", "richardson"] = Field(
        "none",
        description="none: the result of the lattice of numerics.panels elements; richardson: the case is "
        "run to steady state at panels and at 2 x panels elements (the same time step) and each period mean "
        "is extrapolated to N -> inf as 2 X(2N) - X(N), the body lattice's error being first order in 1/N "
        "for a free swimmer at large amplitude; about twice the cost, panels at most 200; the result's "
        "extra field 'extrapolation' holds both lattices' St and the size of the correction "
        "(docs/MODEL.md, The body lattice)",
    )

    @model_validator(mode="after")
    def _shedding_of_the_lattice(self) -> Numerics:
        if self.lattice == "quarter" and self.shedding == "point":
            raise ValueError(
                "numerics.shedding = 'point' is the node lattice's (the paper's scheme: numerics.lattice = "
                "'node'); the quarter lattice sheds into its own wake lattice (leave shedding at 'segment')"
            )
        if self.extrapolation == "richardson":
            if self.method != "panel":
                raise ValueError(
                    "numerics.extrapolation = 'richardson' extrapolates the panel method in its lattice; "
                    "with numerics.method = 'linear' leave it at 'none'"
                )
            if 2 * self.panels > MAX_PANELS:
                raise ValueError(
                    f"numerics.panels must be at most {MAX_PANELS // 2} with numerics.extrapolation "
                    f"= 'richardson' (its finer lattice has 2 x panels elements, at most {MAX_PANELS}); "
                    f"got {self.panels}"
                )
        return self

    @field_validator("panels", "steps_per_period", "max_periods", mode="before")
    @classmethod
    def _integral(cls, v: object) -> object:
        # JSON clients send 40.0 for 40; accept integral floats, refuse 40.5, booleans and strings.
        if isinstance(v, bool):
            raise ValueError("must be an integer, not a boolean")
        if isinstance(v, (str, bytes)):
            raise ValueError("must be an integer, not a string")
        if isinstance(v, float) and v.is_integer():
            return int(v)
        return v


class Spec(_Model):
    """A whole simulation: gait, body, fluid, drag, motion and numerics."""

    gait: Gait = Field(default_factory=WaveGait)
    body: Body = Field(default_factory=Body)
    fluid: Fluid = Field(default_factory=Fluid)
    drag: Drag = Field(default_factory=Drag)
    motion: Motion = Field(default_factory=FreeMotion)
    numerics: Numerics = Field(default_factory=Numerics)

    @model_validator(mode="after")
    def _relative_bounds(self) -> Spec:
        L = self.body.length
        if self.gait.type == "wave":
            a_star = self.gait.amplitude / L
            lam = self.gait.wavelength if self.gait.wavelength is not None else L
            eps = self.gait.epsilon
            spine = spine_amplitude_limit(L, lam, eps)
            if a_star > MAX_A_STAR:
                also = (
                    f"; this wave's spine also needs amplitude < {spine:.4g} m"
                    if spine < MAX_A_STAR * L
                    else ""
                )
                raise ValueError(
                    f"gait.amplitude = {self.gait.amplitude} m gives A* = amplitude/length = {a_star:.4g}; "
                    f"allowed range is 0 <= A* <= {MAX_A_STAR} (amplitude <= {MAX_A_STAR * L:g} m){also}"
                )
            # The tail's largest slope |dy/ds|; an inextensible spine needs it below 1.
            per_amp = _slope_per_amplitude(L, lam, eps)
            if self.gait.amplitude * per_amp >= MAX_SLOPE:
                raise ValueError(
                    f"gait.amplitude = {self.gait.amplitude} m makes the spine slope |dy/ds| reach "
                    f"{self.gait.amplitude * per_amp:.3g} at the tail (wavelength {lam:g} m, epsilon "
                    f"{eps:g}); an inextensible spine needs amplitude < {MAX_SLOPE / per_amp:.4g} m"
                )
        else:
            ratio = self.gait.heave / L
            if ratio > MAX_HEAVE_OVER_CHORD:
                raise ValueError(
                    f"gait.heave = {self.gait.heave} m gives heave/chord = {ratio:.4g}; "
                    f"allowed range is 0 <= heave/chord <= {MAX_HEAVE_OVER_CHORD}"
                )
        return self

    @property
    def period(self) -> float:
        return 1.0 / self.gait.frequency

    @property
    def dt(self) -> float:
        return self.period / self.numerics.steps_per_period

    def with_inputs(self, **inputs: float) -> Spec:
        """This spec with co-simulation inputs applied, validated on the whole spec (pydantic
        ValidationError naming the field and its range). Inputs (INPUTS): ``amplitude`` (m: the
        wave's amplitude, or a heave/pitch plate's heave), ``frequency`` (Hz), ``cp`` and ``alpha``;
        KeyError for any other name."""
        unknown = set(inputs) - set(INPUTS)
        if unknown:
            raise KeyError(f"unknown inputs {sorted(unknown)}; allowed: {', '.join(INPUTS)}")
        data = self.model_dump()
        amplitude_field = "amplitude" if self.gait.type == "wave" else "heave"
        for name, value in inputs.items():
            if name in ("cp", "alpha"):
                data["drag"][name] = value
            else:
                data["gait"][amplitude_field if name == "amplitude" else name] = value
        return Spec.model_validate(data)

    def with_numerics(self, **fields: Any) -> Spec:
        """This spec with ``numerics`` fields replaced, validated on the whole spec (pydantic
        ValidationError, a ValueError, naming the field and its range)."""
        data = self.model_dump(mode="json")
        data["numerics"].update(fields)
        return Spec.model_validate(data)

    def canonical_json(self) -> str:
        """JSON with defaults filled and keys sorted: the identity of a simulation."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))

    def content_hash(self, version: str) -> str:
        return hashlib.sha256(f"{version}\n{self.canonical_json()}".encode()).hexdigest()


_UNION_TAGS = {"gait": {"wave", "heave_pitch"}, "motion": {"free", "towed"}}


def is_union_tag(loc: tuple, i: int) -> bool:
    """Whether loc[i] is the discriminator's tag pydantic inserts after a union field ('gait', 'wave', ...),
    not a key the input holds (an extra key named 'wave' is a key)."""
    return i == 1 and loc[0] in _UNION_TAGS and loc[1] in _UNION_TAGS[loc[0]]


def one_line(text: object) -> str:
    """Text on one line: characters that are not printable (line breaks, NUL) escaped as in repr."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


def field_info(loc: tuple) -> object | None:
    """The pydantic FieldInfo a validation-error location points at, if it is a Spec field."""
    model: type[BaseModel] | None = Spec
    info = None
    for i, part in enumerate(loc):
        if not isinstance(part, str):
            return None
        if is_union_tag(loc, i):
            variants: dict[str, type[BaseModel]] = {
                "wave": WaveGait,
                "heave_pitch": HeavePitchGait,
                "free": FreeMotion,
                "towed": TowedMotion,
            }
            model = variants[part]
            continue
        if model is None:
            return None
        info = model.model_fields.get(part)
        if info is None:
            return None
        ann = info.annotation
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return info


def allowed_range(info, name: str = "value", number=lambda v: f"{v:g}") -> str | None:
    """'a <= name <= b' style range of a field, from its ge/gt/le/lt bounds (None without bounds);
    ``number`` writes each bound (default ``:g``; ``str`` keeps large integers exact)."""
    lo = hi = None
    for m in getattr(info, "metadata", []):
        if getattr(m, "ge", None) is not None:
            lo = f"{number(m.ge)} <="
        if getattr(m, "gt", None) is not None:
            lo = f"{number(m.gt)} <"
        if getattr(m, "le", None) is not None:
            hi = f"<= {number(m.le)}"
        if getattr(m, "lt", None) is not None:
            hi = f"< {number(m.lt)}"
    if lo is None and hi is None:
        return None
    return " ".join(p for p in (lo, name, hi) if p)


def format_validation_error(exc: Exception) -> str:
    """One line: 'field: message (got value; allowed range)' per problem, joined by '; '."""
    from pydantic import ValidationError

    if not isinstance(exc, ValidationError):
        return str(exc)
    parts = []
    for err in exc.errors():
        loc = tuple(err["loc"])
        # An empty key shows as '' (not as nothing, which reads as a whole-spec check).
        name = ".".join(
            str(p) or "''" for i, p in enumerate(loc) if not is_union_tag(loc, i) and not isinstance(p, int)
        )
        msg = err["msg"].removeprefix("Value error, ")
        if not name:  # a whole-spec check: its message names the field itself
            parts.append(msg)
            continue
        extra = []
        value = err.get("input")
        if isinstance(value, int) and value.bit_length() > 1000:  # repr refuses ints over 4300 digits
            extra.append(f"got an integer of {value.bit_length()} bits")
        elif isinstance(value, (int, float, str, bool)) or value is None:
            extra.append(f"got {value!r}")
        rng = allowed_range(field_info(loc))
        if rng:
            extra.append(f"allowed range {rng}")
        parts.append(f"{name}: {msg}" + (f" ({'; '.join(extra)})" if extra else ""))
    return one_line("; ".join(parts))
