"""Convergence in the time step and in the far-wake cutoff.

References: Richardson extrapolations from the finer time steps (the converged value in dt), and
runs whose frozen-wake cutoff is 4x longer (40 body lengths).

Machine-to-machine spread. numba's fastmath lets each CPU reorder the Biot-Savart sums; the towed
swimmer's rolled-up far wake then amplifies the last-digit differences. Estimated here by running
the same cases with the kernels compiled without fastmath (FLEXSWIM_FASTMATH=0) against with it:
the thrusts below agreed to 1e-11 relative (20 periods, U = 0.7 m/s) and 3e-7 (40 periods, U = 1
m/s, the wake rolled up and frozen); between two x86 machines the towed thrust at U = 0.7 m/s was
seen to differ in its 4th digit (1e-4). Every bound below is at least 3x the larger of these.
"""

import pytest
from flexswim.fmu.model.schema import Spec
from flexswim.fmu.model.simulation import Simulation
from support.physics import freeze_case, harmonic, last_period, observed_order, plate_spec, run_periods


def towed_thrust(
    steps_per_period: int,
    periods: int,
    wake_cutoff: float = 10.0,
    speed: float = 0.7,
    amplitude: float = 0.2,
):
    """Mean thrust (N/m) over the last two periods of a towed swimmer at the default gait."""
    spec = Spec.model_validate(
        {
            "gait": {"amplitude": amplitude},
            "motion": {"type": "towed", "speed": speed},
            "numerics": {"steps_per_period": steps_per_period, "wake_cutoff": wake_cutoff},
        }
    )
    sim = Simulation(spec)
    sim.advance(periods * spec.period)
    thrust = sim.record("thrust")
    return float(thrust[-2 * steps_per_period :].mean())


def test_plate_lift_converges_at_second_order_in_dt():
    """Heaving plate on the node lattice (k = 1, N = 20): the lift amplitude at dt = T/20, T/40, T/80
    converges with an observed order near 2 (first-order shedding would give 1). The quarter
    lattice's time-step error is three orders smaller: test_quarter.py."""
    amps = []
    for spp in (20, 40, 80):
        spec = plate_spec(1.0, heave=0.05, panels=20, spp=spp, vortex_core=0.02, lattice="node")
        sim = run_periods(spec, 8)
        amps.append(abs(harmonic(sim, "lateral_force")))
    order = observed_order(*amps)
    assert 1.7 < order < 3.0, (amps, order)


@pytest.mark.slow
def test_swimmer_thrust_in_the_linear_limit_converges_at_second_order_in_dt():
    """Towed wave swimmer in the linear limit (A* = 0.02, U = 0.4 m/s, slip 0.4: the thrust does
    not nearly cancel), 12 periods, T/20 .. T/160, the default (quarter) lattice. The observed order
    of the finest three is at least 2 (measured 3.16: 0.120729, 0.122010, 0.122089, 0.122097 N/m; the
    node lattice's was 1.90) and the default T/40 is within 0.5 % of the order-2 Richardson
    extrapolation from T/80 and T/160 (measured 0.07 %; node lattice 0.16 %; fastmath spread 1e-11).
    The upper bound on the order only catches differences that stopped shrinking regularly."""
    f = [towed_thrust(n, periods=12, speed=0.4, amplitude=0.02) for n in (20, 40, 80, 160)]
    order = observed_order(*f[1:])
    extrapolated = f[3] + (f[3] - f[2]) / 3.0
    error = abs(f[1] - extrapolated) / abs(extrapolated)
    assert 1.8 < order < 4.5, (f, order)
    assert error < 0.005, (f, error)


@pytest.mark.slow
def test_default_time_step_makes_the_zero_thrust_speed_accurate_to_half_a_percent():
    """Towed wave swimmer at the paper's amplitude (A* = 0.2), 20 periods, near the speed where its
    mean thrust vanishes (about 0.67 m/s, the drag-free self-propelled speed with the lateral
    recoil held fixed). There the thrust is a small difference of large lateral forces (1.4 N/m
    against 380), so its relative error means little; what the time step costs is the error in
    that speed: dU = dT / |dT/dU|.

    dT: the thrust at the default T/40 against its extrapolation from T/80 and T/160 at first
    order (the observed order here is 1.3, so first order is the conservative choice); dT/dU from
    T/40 at 0.65 and 0.75 m/s. Measured: thrust -1.3812, -1.4492, -1.4762 N/m, slope -49 N/m per
    m/s, dU/U = 0.35 %. The spread (4th digit of the thrust between machines) moves dU/U by
    < 0.001 %.
    """
    f1, f2, f3 = (towed_thrust(n, periods=20) for n in (40, 80, 160))
    extrapolated = f3 + (f3 - f2)
    slope = (towed_thrust(40, periods=20, speed=0.75) - towed_thrust(40, periods=20, speed=0.65)) / 0.1
    speed_error = abs(f1 - extrapolated) / abs(slope) / 0.7
    msg = (
        f"thrust {f1:.4f} {f2:.4f} {f3:.4f} N/m; observed order {observed_order(f1, f2, f3):.2f}; "
        f"slope {slope:.2f} N/m per m/s; speed error at T/40 {speed_error:.2%}"
    )
    print(msg)
    assert slope < 0, msg
    assert speed_error < 0.005, msg


@pytest.mark.slow
def test_default_wake_cutoff_costs_less_than_half_a_percent():
    """Frozen far wake beyond 10 L against one frozen beyond 40 L, after 40 periods (40 L of wake)."""
    short = towed_thrust(40, periods=40, wake_cutoff=10.0, speed=1.0)
    long = towed_thrust(40, periods=40, wake_cutoff=40.0, speed=1.0)
    assert abs(short - long) / abs(long) < 0.005, (short, long)


def test_freezing_the_first_vortices_shifts_no_force():
    """Heaving plate with leading-edge suction (k = 2, h0/b = 0.02, default numerics: 20 panels,
    T/40, core 0.02 L): the first wake vortices pass 10 L and freeze during period 7. In period 12
    the mean thrust (pressure plus suction) equals that of a run frozen beyond 40 L within 0.5 %
    (measured 0.0003 %), and so does the mean impulse force, the independent check of the total
    (measured 0.14 %).

    Before, the suction was the impulse force minus the pressure force, so this thrust was the
    impulse force, and it dropped by 3.6 % at the freeze: the frozen vortices act on the body but
    the body no longer moved them (no reaction: 1.7 %), and the Adams-Bashforth histories of the
    free vortices kept the frozen ones' velocity for two more steps (1.9 % at T/40, 0.7 % at T/80,
    0.3 % at T/160).
    """
    means = {}
    for cutoff in (10.0, 40.0):
        sim = freeze_case(cutoff)
        assert (sim.frozen_vortices > 0) == (cutoff == 10.0)
        means[cutoff] = (last_period(sim, "thrust")[1].mean(), last_period(sim, "impulse_x")[1].mean())
    (thrust, impulse), (thrust_ref, impulse_ref) = means[10.0], means[40.0]
    assert abs(thrust / thrust_ref - 1) < 0.005, means
    assert abs(impulse / impulse_ref - 1) < 0.005, means
