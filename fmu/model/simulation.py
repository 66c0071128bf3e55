"""The step interface: one object holding the whole state of a swimmer, advanced a step at a time.

``Simulation(spec)`` builds the gait (any :class:`.gaits.Gait`) and the flow; ``step()`` advances by
the solver's own time step dt = 1 / (f0 * steps_per_period) (f0: the frequency at the start),
``advance(duration)`` by any duration (the last step is shortened so the time lands exactly). The
steady-state runner, the FMU and the service all drive this object. Gait inputs and drag
coefficients may be changed between steps, only through :meth:`set_inputs` (validated on the whole
spec, each with its ramp); the beat phase is integrated from the frequency, so the shape stays
continuous when the frequency changes.

Status: ``"ready"`` before the first step, ``"running"`` after, ``"failed"`` once the state became
non-finite (``failure`` says why); a failed simulation refuses to step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .drag import drag_on
from .gaits import Gait, gait_from_spec
from .panel import BACKWARD_ORDER, BodyState, Dynamics, FlowSolution, VortexFlow, backward_weights
from .quarter import QuarterFlow
from .schema import Spec

RECORD_FIELDS = (
    "t",  # s
    "theta",  # beat phase, rad
    "x",  # reference point, m
    "y",
    "U",  # reference point velocity, m/s
    "V",
    "thrust",  # hydrodynamic force along +x (pressure, plus suction if selected), N/m
    "lateral_force",  # hydrodynamic force along +y, N/m
    "pressure_x",  # normal panel forces only
    "pressure_y",
    "impulse_x",  # vortex-impulse force (total, suction included)
    "impulse_y",
    "suction_x",
    "suction_y",
    "drag",  # parasitic drag magnitude, N/m (opposes forward motion)
    "bound_circulation",  # m^2/s
    "total_circulation",  # bound + wake, zero by Kelvin
    "power",  # deformation power the body spends, W/m (see Simulation.deformation_power)
    "moment",  # hydrodynamic moment about the gait's moment point, nose-up positive, N m/m
)


AMPLITUDE_RAMP_PERIODS = 1.0  # a new amplitude input is reached over this many beat periods
# Coupling of the flow and Newton's law within a step: a relaxed fixed-point iteration.
COUPLING_TOL = 1e-10
COUPLING_STALL = 1e-8
COUPLING_MAX_ITER = 60


class SimulationFailed(RuntimeError):
    """The state became non-finite; the simulation cannot go on."""


def make_flow(spec: Spec) -> VortexFlow | QuarterFlow:
    """The flow of the spec's body lattice (numerics.lattice): the quarter lattice, or the node lattice
    with the spec's shedding scheme."""
    L, num = spec.body.length, spec.numerics
    core, cutoff = num.vortex_core * L, num.wake_cutoff * L
    if num.lattice == "quarter":
        return QuarterFlow(L, spec.fluid.density, core, cutoff, num.panels)
    return VortexFlow(L, spec.fluid.density, core, cutoff, shedding=num.shedding)


@dataclass
class Inputs:
    """What a co-simulation master may change between steps."""

    amplitude: float
    frequency: float
    cp: float
    alpha: float


class Simulation:
    """A swimmer (free or towed) in a 2D inviscid fluid; see the module docstring.

    ``frequency_ramp_periods``: a new frequency input is reached over this many (new) beat periods
    along a half cosine, the step's frequency taken at its midpoint (0, the default: at once; the FMU
    ramps, so that a frequency step makes no force spike).
    """

    def __init__(self, spec: Spec, initial_speed: float | None = None, frequency_ramp_periods: float = 0.0):
        self.spec = spec
        self.flow = make_flow(spec)
        self.gait: Gait = gait_from_spec(spec, stations=self.flow.stations)
        self.dt = spec.dt
        self.inputs = Inputs(self.gait.amplitude, spec.gait.frequency, spec.drag.cp, spec.drag.alpha)
        self.towed = spec.motion.type == "towed"
        # Inertia of the reference point along x and y (kg/m): both the body's mass, except that
        # the steady-state runner may lower the axial one for a fast start.
        self.mass = np.array([spec.body.mass, spec.body.mass])
        u0 = spec.motion.speed if spec.motion.type == "towed" else (initial_speed or 0.0)
        self.t = 0.0
        self.theta = 0.0
        self.position = np.zeros(2)
        self.velocity = np.array([u0, 0.0])
        self.status = "ready"
        self.failure: str | None = None
        self.steps = 0
        self._rec = np.empty((1024, len(RECORD_FIELDS)))  # one row per recorded instant
        self._n_rec = 0
        self.solution: FlowSolution | None = None
        self.frequency_ramp_periods = frequency_ramp_periods
        self._ramp: tuple[float, float, float, float] | None = None  # amplitude: (t0, A0, A1, duration)
        self._f_ramp: tuple[float, float, float, float] | None = None  # frequency: (t0, f0, f1, duration)
        self._motion: list[tuple[np.ndarray, np.ndarray]] = []  # (position, velocity), last few
        self._shape_cache: tuple | None = None  # (key, shape) of the last phase and time asked for
        self.settled_at: float | None = (
            None  # when the first wake vortices froze (s): the wake's transient ends
        )

    @property
    def frozen_vortices(self) -> int:
        """Wake vortices frozen so far (beyond numerics.wake_cutoff): 0 until the wake has reached it."""
        return int(self.flow.wake.first_active)

    # -- inputs ---------------------------------------------------------------------------------
    def set_inputs(self, **changes: float) -> None:
        """Change amplitude (m), frequency (Hz), cp or alpha from the next step on.

        Values are validated against the schema on the whole spec (pydantic ValidationError naming
        the field and its range; nothing changes then). The frequency acts at once (the phase is
        integrated, so the shape stays continuous), or along its ramp (``frequency_ramp_periods``);
        a new amplitude is approached over AMPLITUDE_RAMP_PERIODS beat periods (half-cosine ramp),
        with the ramp's rate in the body velocities, so shape and no-penetration stay consistent (an
        instant change would make the spine jump).
        """
        self.spec.with_inputs(**changes)  # validates, or raises
        if "amplitude" in changes and changes["amplitude"] != self.inputs.amplitude:
            a_now, _ = self.amplitude_at(self.t)
            ramp = AMPLITUDE_RAMP_PERIODS / changes.get("frequency", self.inputs.frequency)
            self._ramp = (self.t, a_now, float(changes["amplitude"]), ramp)
        f_now = self.inputs.frequency
        self.inputs = replace(self.inputs, **{k: float(v) for k, v in changes.items()})
        if "frequency" in changes and self.frequency_ramp_periods > 0.0:
            f1 = float(changes["frequency"])
            self._f_ramp = (self.t, f_now, f1, self.frequency_ramp_periods / f1)
            self._ramp_frequency(self.t + 0.5 * self.dt)

    def amplitude_at(self, t: float) -> tuple[float, float]:
        """Gait amplitude (m) and its rate (m/s) at time t, following the current ramp."""
        if self._ramp is None:
            return self.inputs.amplitude, 0.0
        t0, a0, a1, duration = self._ramp
        s = (t - t0) / duration
        if s >= 1.0 - 1e-9:  # steps summing to the ramp's duration land on its end
            return a1, 0.0
        # Half-cosine: the rate is continuous (zero at both ends), so the body accelerates smoothly.
        c = 0.5 * (1.0 - math.cos(math.pi * s))
        return a0 + (a1 - a0) * c, (a1 - a0) * 0.5 * math.pi * math.sin(math.pi * s) / duration

    def frequency_at(self, t: float) -> float:
        """The beat frequency (Hz) at time t: the input, or the half-cosine ramp towards it."""
        if self._f_ramp is None:
            return self.inputs.frequency
        t0, f0, f1, duration = self._f_ramp
        s = min(max((t - t0) / duration, 0.0), 1.0)
        return f0 + (f1 - f0) * 0.5 * (1.0 - math.cos(math.pi * s))

    def _ramp_frequency(self, t_mid: float) -> None:
        """Set the frequency of the coming step from the ramp at its midpoint t_mid (second order in
        the phase); end the ramp once the midpoint is past it."""
        if self._f_ramp is None:
            return
        self.inputs.frequency = self.frequency_at(t_mid)
        if t_mid >= self._f_ramp[0] + self._f_ramp[3]:
            self.inputs.frequency, self._f_ramp = self._f_ramp[2], None

    @property
    def omega(self) -> float:
        """The beat's angular frequency 2 pi f (rad/s), f the current step's frequency."""
        return 2.0 * math.pi * self.inputs.frequency

    def parasitic_drag(self, U: float) -> tuple[float, float]:
        """The parasitic drag along x (N/m) at forward speed U (m/s) and its derivative, with the
        current drag inputs (:func:`.drag.parasitic_drag`)."""
        force, slope = drag_on(self.spec, U, self.inputs.cp, self.inputs.alpha)
        return float(force), float(slope)

    # -- kinematics -----------------------------------------------------------------------------
    def body_state(
        self, theta: float, position: np.ndarray, velocity: np.ndarray, t: float | None = None
    ) -> BodyState:
        """Nodes in the inertial frame at phase theta (and time t, for an amplitude ramp)."""
        x, y, u, v, tx, ty = self._shape(theta, self.t if t is None else t)
        return BodyState(x + position[0], y + position[1], u + velocity[0], v + velocity[1], tx, ty)

    def _shape(self, theta: float, t: float) -> tuple:
        """The gait's stations relative to the reference point at phase theta and time t: x, y, u, v
        and the tangents (None where the flow needs none). Kept for the step's iterations, which
        ask for the same phase and time."""
        key = (theta, t, self.omega, self.inputs.amplitude, self._ramp)
        if self._shape_cache is not None and self._shape_cache[0] == key:
            return self._shape_cache[1]
        amp, rate = self.amplitude_at(t)
        self.gait = self.gait.with_amplitude(amp)
        x, y, u, v = self.gait.shape(theta, self.omega)
        if rate:
            # d(shape)/dA by a central difference: the wave's x depends on A through sqrt(1 - y'^2).
            eps = 1e-6 * max(amp, 1e-3 * self.spec.body.length)
            xp, yp, _, _ = self.gait.with_amplitude(amp + eps).shape(theta, self.omega)
            xm, ym, _, _ = self.gait.with_amplitude(amp - eps).shape(theta, self.omega)
            u = u + rate * (xp - xm) / (2 * eps)
            v = v + rate * (yp - ym) / (2 * eps)
        tx, ty = self.gait.tangents(theta) if self.flow.needs_tangents else (None, None)
        shape = (x, y, u, v, tx, ty)
        self._shape_cache = (key, shape)
        return shape

    # -- stepping ---------------------------------------------------------------------------------
    def step(self, dt: float | None = None) -> None:
        """Advance by dt (default: the solver's own step)."""
        if self.status == "failed":
            raise SimulationFailed(self.failure)
        if self.status == "ready":
            self._start()
        h = self.dt if dt is None else dt
        self._ramp_frequency(self.t + 0.5 * h)
        theta = self.theta + self.omega * h
        t = self.t + h
        try:
            if self.towed:
                velocity = self.velocity
                position = self.position + h * velocity
                self.flow.convect_wake(h)
                body = self.body_state(theta, position, velocity, t)
                sol = self.flow.solve(body, t)
            else:
                self.flow.convect_wake(h)
                position, velocity, body, sol = self._coupled_step(t, theta)
        except (np.linalg.LinAlgError, ZeroDivisionError, FloatingPointError) as exc:
            # A NaN or inf reaching the linear solve: numba's solver raises on it when compiled
            # without fastmath (FLEXSWIM_FASTMATH=0); with fastmath the NaN propagates to the check below.
            self.status = "failed"
            self.failure = f"non-finite flow solution at t = {t:.6g} s (step {self.steps + 1}): {exc}"
            raise SimulationFailed(self.failure) from exc
        self._accept(t, theta, position, velocity, body, sol)

    def _coupled_step(self, t: float, theta: float):
        """Solve the flow and Newton's law together at time t: a relaxed fixed-point iteration on the
        velocity (the lagged drag, slip and suction terms), returning (position, velocity, body,
        solution).

        Backward differences of the same order as the flow's give dU/dt and dX/dt = U. The
        iteration stops once the velocity changes by < COUPLING_TOL of its scale; it converges in a
        few iterations because the added-mass coupling (the stiff part) is inside the linear solve.
        """
        past = self.flow.history[-BACKWARD_ORDER:]
        w = backward_weights(tuple(p.t for p in past) + (t,))
        hist = self._motion[-len(past) :]
        vel_hist = sum(wi * m[1] for wi, m in zip(w[:-1], hist, strict=True))
        pos_hist = sum(wi * m[0] for wi, m in zip(w[:-1], hist, strict=True))
        lagged = None
        extra = np.zeros(2)
        # The position comes from a predicted velocity (quadratic extrapolation of the last three)
        # and stays fixed while the velocity is iterated: with wake vortices close to a slow body,
        # moving the body with each iterate makes the map non-contractive. The error is that of
        # the predictor in dX/dt = U, O(dt^3) per step.
        vel = [m[1] for m in hist]
        u_pred = 3 * vel[-1] - 3 * vel[-2] + vel[-3] if len(vel) >= 3 else vel[-1]
        position = (u_pred - pos_hist) / w[-1]
        # The iteration starts from the prediction (the quarter lattice), or from the last velocity
        # (the node lattice, whose numbers stay those it was measured with).
        start = u_pred if self.flow.start_from_prediction else self.velocity
        iterate = _Relaxation(start.copy(), self.inputs.frequency * self.spec.body.length)
        for _ in range(COUPLING_MAX_ITER):
            guess = iterate.value
            body = self.body_state(theta, position, guess, t)
            drag, slope = self.parasitic_drag(guess[0])
            dynamics = Dynamics(
                self.mass, vel_hist, guess, drag, slope, extra, lagged, self.gait.lateral_recoil, u_pred
            )
            sol = self.flow.solve(body, t, dynamics)
            lagged = sol.lagged
            if self.spec.numerics.leading_edge_suction:
                extra = sol.suction
            assert sol.velocity is not None  # a solve with dynamics solves for the velocity
            if iterate.update(sol.velocity):
                return position, iterate.value, self.body_state(theta, position, iterate.value, t), sol
            if iterate.diverged:
                break
        self.status = "failed"
        self.failure = (
            f"the coupling of the flow and Newton's law did not converge at t = {t:.6g} s (velocity "
            f"change {iterate.change:.3g} m/s after {COUPLING_MAX_ITER} iterations)"
        )
        raise SimulationFailed(self.failure)

    def advance(self, duration: float) -> None:
        """Advance by ``duration`` seconds in solver steps, the last one shortened to land exactly."""
        end = self.t + duration
        while end - self.t > 1e-9 * self.dt:
            self.step(min(self.dt, end - self.t))

    def _start(self) -> None:
        body = self.body_state(self.theta, self.position, self.velocity)
        if self.towed:
            sol = self.flow.start(body, self.t)
        else:
            sol = self.flow.start(body, self.t, self.mass, self.gait.lateral_recoil)
            self.velocity = self.velocity + sol.velocity
        self.status = "running"
        self.solution = sol
        self._motion = [(self.position.copy(), self.velocity.copy())]
        self._record(sol)

    def _accept(self, t, theta, position, velocity, body, sol) -> None:
        # A NaN or inf anywhere makes the sum non-finite: one cheap check per step.
        if not math.isfinite(float(sol.gamma.sum()) + float(sol.force_pressure.sum())):
            self.status = "failed"
            self.failure = f"non-finite flow solution at t = {t:.6g} s (step {self.steps + 1})"
            raise SimulationFailed(self.failure)
        self.flow.commit(body, sol)
        if self.settled_at is None and self.flow.wake.first_active > 0:
            self.settled_at = t
        self.t, self.theta, self.position, self.velocity = t, theta, position, velocity
        self.solution = sol
        self.steps += 1
        if not self.towed:
            self._motion = self._motion[-(BACKWARD_ORDER - 1) :] + [(position.copy(), velocity.copy())]
        self._record(sol)

    def hydrodynamic_force(self, sol: FlowSolution) -> np.ndarray:
        f = sol.force_pressure
        if self.spec.numerics.leading_edge_suction:
            f = f + sol.suction
        return f

    def deformation_power(self, sol: FlowSolution) -> float:
        """Power the body spends on its deformation, W/m (the flow's loads against the shape's
        velocities relative to the reference point; see the flow's deformation_power). This is the P
        of linear theory's energy balance P = U (T_p + S) + E (see ``linear``): the work of the force
        on the reference point's own motion, F . (U, V), is left out (it goes to the body's kinetic
        energy and the parasitic drag). Zero before the first solve with a history (the initial state).
        """
        return self.flow.deformation_power(sol, self.velocity)

    def hydrodynamic_moment(self, sol: FlowSolution) -> float:
        """Moment of the hydrodynamic loads, N m/m, counter-clockwise (nose-up: the head is at +x), about
        the gait's moment point (gaits.Gait.moment_point: a wave swimmer's reference point, a plate's
        pivot) at the committed state: the pressure loads (the flow's pressure_moment) and, with
        numerics.leading_edge_suction, the suction acting at the head (as hydrodynamic_force)."""
        dx, dy = self.gait.moment_point(self.theta)
        point = np.array([self.position[0] + dx, self.position[1] + dy])
        moment = self.flow.pressure_moment(sol, point)
        if self.spec.numerics.leading_edge_suction:
            head = self.flow.committed_body
            ax, ay = head.x[0] - point[0], head.y[0] - point[1]
            moment += float(ax * sol.suction[1] - ay * sol.suction[0])
        return moment

    def _record(self, sol: FlowSolution) -> None:
        f = self.hydrodynamic_force(sol)
        r = self._rec
        values = (
            self.t,
            self.theta,
            self.position[0],
            self.position[1],
            self.velocity[0],
            self.velocity[1],
            f[0],
            f[1],
            sol.force_pressure[0],
            sol.force_pressure[1],
            sol.force_impulse[0],
            sol.force_impulse[1],
            sol.suction[0],
            sol.suction[1],
            -self.parasitic_drag(self.velocity[0])[0],
            sol.bound_circulation,
            self.flow.total_circulation(),
            self.deformation_power(sol),
            self.hydrodynamic_moment(sol),
        )
        if self._n_rec == r.shape[0]:
            self._rec = r = np.concatenate((r, np.empty_like(r)))
        r[self._n_rec] = values
        self._n_rec += 1

    def records(self) -> dict[str, np.ndarray]:
        """Time series of every recorded quantity (see RECORD_FIELDS), one entry per step."""
        r = self._rec[: self._n_rec]
        return {k: r[:, i] for i, k in enumerate(RECORD_FIELDS)}

    def record(self, name: str) -> np.ndarray:
        """One recorded time series (a view; see RECORD_FIELDS)."""
        return self._rec[: self._n_rec, RECORD_FIELDS.index(name)]


class _Relaxation:
    """The velocity iterate of the coupled step, with Aitken's (Irons-Tuck) dynamic relaxation: plain
    steps where the fixed point contracts fast, damped ones where it oscillates (through the lagged
    drag and slip terms near U = 0)."""

    def __init__(self, start: np.ndarray, speed_scale: float):
        self.value = start
        self.scale = max(float(np.abs(start).max()), speed_scale)
        self.factor = 1.0  # the relaxation factor
        self.previous: np.ndarray | None = None  # the last update direction
        self.change = math.inf
        self.best = math.inf
        self.stalled = 0
        self.diverged = False

    def update(self, new: np.ndarray) -> bool:
        """Relax towards the solve's velocity ``new``; True once converged, or stalled at round-off
        (no progress for 5 iterations, below COUPLING_STALL of the scale)."""
        guess = self.value
        change = float(np.abs(new - guess).max())
        d = new - guess
        if self.previous is not None:
            dd = d - self.previous
            denom = float(dd @ dd)
            if denom > 0.0:
                self.factor = min(max(-self.factor * float(self.previous @ dd) / denom, 0.05), 1.0)
        self.value = guess + self.factor * d
        self.previous = d
        self.change = change
        if not np.isfinite(change):
            self.diverged = True
            return False
        bound = max(self.scale, float(np.abs(new).max()))
        self.stalled = self.stalled + 1 if change >= self.best else 0
        self.best = min(self.best, change)
        return change <= COUPLING_TOL * bound or (self.stalled >= 5 and self.best <= COUPLING_STALL * bound)
