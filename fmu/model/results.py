"""The steady-state result of one simulation, as a pydantic model beside :class:`.schema.Spec`.

Both methods of the core return it, built in one place (:meth:`CaseResult.build`, which derives St,
Re, Sw and A* and the towed coefficients): :func:`.steady.run` for the panel method and
:func:`.linear.linear_result` for linear theory. Its JSON form (:meth:`CaseResult.document`) is what
crosses a process boundary (a Dask worker, the service's store, ``--json``); the service's OpenAPI
responses, the HTTP client and the CLI's field list use this one model. Units: SI; forces per unit
span. Fields not listed here (diagnostics such as ``wall_time``, ``fast_start_periods`` or the Dask
``worker``) are kept as extras.
"""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr

from . import __version__
from .schema import Spec


class CaseResult(BaseModel):
    """Steady state of one simulation (period means over the last ``averaged_periods`` periods)."""

    model_config = ConfigDict(extra="allow")

    St: float | None = Field(None, description="Strouhal number f A / U (None until U > 0)")
    Re: float | None = Field(None, description="Reynolds number U L / nu")
    Sw: float | None = Field(None, description="swimming number omega A L / nu")
    A_star: float | None = Field(None, description="tail-beat amplitude (peak to peak) over body length")
    U: float | None = Field(None, description="period-mean forward speed of the reference point [m/s]")
    thrust: float | None = Field(
        None, description="period-mean hydrodynamic force along the swimming direction [N/m]"
    )
    drag: float | None = Field(None, description="period-mean parasitic drag [N/m]")
    power: float | None = Field(
        None,
        description="period-mean power the body spends on its deformation, "
        "P = -<int delta_p n . (v - U_ref) ds> (docs/MODEL.md, Power) [W/m]",
    )
    power_coefficient: float | None = Field(
        None, description="P / (0.5 rho U^3 L), U the mean speed (None unless U > 0); not the drag's C_P"
    )
    cost_of_transport: float | None = Field(
        None,
        description="P / (M U): energy spent per unit body mass and distance travelled (M: the mass per "
        "span; None unless U > 0) [J/(kg m)]",
    )
    periods: int | None = Field(None, description="beat periods simulated")
    converged: bool = Field(False, description="steady state reached within numerics.tolerance")
    residual: float | None = Field(None, description="last estimate of the relative distance to steady state")
    failure: str | None = Field(None, description="why the run did not converge or failed; None otherwise")
    spec: dict = Field(default_factory=dict, description="the full validated spec, defaults filled")
    version: str | None = Field(None, description="model version that computed it")
    thrust_coefficient: float | None = Field(
        None, description="towed runs: mean force along the swimming direction / (0.5 rho U^2 L)"
    )
    lift_coefficient_amplitude: float | None = Field(
        None, description="towed runs: first-harmonic lateral force amplitude / (0.5 rho U^2 L)"
    )
    moment_coefficient_amplitude: float | None = Field(
        None,
        description="towed runs: |M_1| / (0.5 rho U^2 L^2), M_1 the first harmonic of the hydrodynamic "
        "moment M about the gait's moment point (a plate's pivot, a wave swimmer's reference point; "
        "nose-up positive; docs/MODEL.md, Moment), M ~ |M_1| sin(theta + phase), theta the beat phase",
    )
    moment_coefficient_phase: float | None = Field(
        None,
        description="towed runs: the phase of M_1 in degrees, (-180, 180], by which the moment leads "
        "sin(theta), theta the beat phase (a plate heaves h0 sin(theta); the wave is "
        "y ~ sin(2 pi s / lambda - theta))",
    )
    froude_efficiency: float | None = Field(
        None,
        description="towed runs: U thrust / P, thrust the result's (pressure, with suction when "
        "numerics.leading_edge_suction); None unless P > 0",
    )
    V_amplitude: float | None = Field(None, description="half the peak-to-peak lateral speed [m/s]")
    averaged_periods: int | None = Field(None, description="periods the means are taken over")
    wall_time: float | None = Field(None, description="wall time of the run [s]")
    study: str | None = Field(None, description="in a sweep: the study the case belongs to")
    hash: str | None = Field(None, description="in a sweep: content hash of the spec and model version")

    # The Simulation the result came from, when the runner was asked to keep it (for figures and time
    # series); never part of the document.
    _simulation: Any = PrivateAttr(default=None)

    @classmethod
    def build(  # noqa: PLR0913 - keyword-only: the fields of a result, each named
        cls,
        spec: Spec,
        *,
        frequency: float,
        amplitude: float,
        periods: int,
        converged: bool,
        residual: float | None,
        failure: str | None = None,
        U: float | None = None,
        thrust: float | None = None,
        drag: float | None = None,
        lift_amplitude: float | None = None,
        power: float | None = None,
        moment_harmonic: complex | None = None,
        **extras: Any,
    ) -> CaseResult:
        """The result of a run of ``spec`` at beat ``frequency`` (Hz) and tail excursion ``amplitude``
        A (m, peak to peak): St = f A / U (None unless U > 0), Re = |U| L / nu, Sw = omega A L / nu,
        A* = A / L; for a towed run with U > 0 also thrust_coefficient = thrust / q and, from the
        lateral force's first-harmonic amplitude ``lift_amplitude`` (N/m),
        lift_coefficient_amplitude = lift_amplitude / q, q = 0.5 rho U^2 L, and from the moment's
        first harmonic ``moment_harmonic`` (N m/m, complex X with M ~ Im(X e^{i theta}), theta the
        beat phase) moment_coefficient_amplitude = |X| / (q L) and moment_coefficient_phase =
        arg X in degrees. From the mean ``power`` P
        (W/m): power_coefficient = P / (0.5 rho U^3 L) and cost_of_transport = P / (M U) (None unless
        U > 0), and for a towed run froude_efficiency = U thrust / P (None unless P > 0). A residual
        that is not finite is None. ``extras``: further fields (method-specific diagnostics)."""
        L, nu = spec.body.length, spec.fluid.viscosity
        fields: dict[str, Any] = {
            "St": None,
            "Re": None,
            "Sw": 2.0 * math.pi * frequency * amplitude * L / nu,
            "A_star": amplitude / L,
            "U": None,
            "thrust": None,
            "drag": None,
            "power": None,
            "power_coefficient": None,
            "cost_of_transport": None,
            "periods": periods,
            "converged": bool(converged),
            "residual": residual if residual is not None and math.isfinite(residual) else None,
            "failure": failure,
            "spec": spec.model_dump(mode="json"),
            "version": __version__,
        }
        if U is not None:
            fields.update(
                U=U,
                thrust=thrust,
                drag=drag,
                Re=abs(U) * L / nu,
                St=frequency * amplitude / U if U > 0 else None,
            )
        fields.update(extras)
        if U is not None and power is not None:
            fields.update(power_fields(spec, U, thrust, power))
        if spec.motion.type == "towed" and U is not None and U > 0 and thrust is not None:
            q = 0.5 * spec.fluid.density * U * U * L
            fields["thrust_coefficient"] = thrust / q
            if lift_amplitude is not None:
                fields["lift_coefficient_amplitude"] = lift_amplitude / q
            if moment_harmonic is not None:
                fields.update(moment_fields(spec, U, moment_harmonic))
        return cls(**fields)

    def document(self) -> dict[str, Any]:
        """The JSON-ready form: every field that was given (a free run has no towed coefficients)."""
        return self.model_dump(exclude_unset=True)

    @property
    def simulation(self) -> Any:
        """The Simulation this result came from, if the runner kept it (else None)."""
        return self._simulation


def power_fields(spec: Spec, U: float, thrust: float | None, power: float) -> dict[str, Any]:
    """The power fields of a result from the mean power P (W/m), the mean speed U (m/s) and the mean
    thrust (N/m): power, power_coefficient = P / (0.5 rho U^3 L) and cost_of_transport = P / (M U)
    (the last two None unless U > 0) and, for a towed run with a thrust, froude_efficiency =
    U thrust / P (None unless P > 0). CaseResult.build uses it; so may any face reporting them."""
    L, rho, M = spec.body.length, spec.fluid.density, spec.body.mass
    fields: dict[str, Any] = {"power": power}
    if U > 0:
        fields.update(power_coefficient=power / (0.5 * rho * U**3 * L), cost_of_transport=power / (M * U))
    if spec.motion.type == "towed" and thrust is not None:
        fields["froude_efficiency"] = U * thrust / power if power > 0 else None
    return fields


def moment_fields(spec: Spec, U: float, moment_harmonic: complex) -> dict[str, Any]:
    """A towed run's moment fields from the moment's first harmonic X (N m/m; M ~ Im(X e^{i theta}),
    theta the beat phase) at the towed speed U > 0: moment_coefficient_amplitude = |X| / (0.5 rho
    U^2 L^2) and moment_coefficient_phase = arg X in degrees, (-180, 180]."""
    L, rho = spec.body.length, spec.fluid.density
    X = complex(moment_harmonic)
    return {
        "moment_coefficient_amplitude": abs(X) / (0.5 * rho * U * U * L * L),
        "moment_coefficient_phase": math.degrees(math.atan2(X.imag, X.real)),
    }


# The contract fields every result carries (a towed run adds TOWED_FIELDS); the rest are extras.
RESULT_FIELDS = (
    *("St", "Re", "Sw", "A_star", "U", "thrust", "drag"),
    *("power", "power_coefficient", "cost_of_transport"),
    *("periods", "converged", "residual", "spec", "version"),
)
TOWED_FIELDS = (
    *("thrust_coefficient", "lift_coefficient_amplitude", "froude_efficiency"),
    *("moment_coefficient_amplitude", "moment_coefficient_phase"),
)
