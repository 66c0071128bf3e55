"""The fitting routines recover known coefficients from synthetic data made with the model
equations plus noise (within two standard errors)."""

import math

import numpy as np
import pytest
from flexswim.fmu.studies import fits as an

P, K0, K2, K3 = 1.1, 0.8, 0.35, 2.5
K1 = P - K2 / P


def noisy(x, rel, rng):
    return x * (1 + rel * rng.standard_normal(np.shape(x)))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def within(est, true, k=2.0):
    return abs(est["value"] - true) <= k * est["stderr"]


def test_p_from_vortex_drag_cases(rng):
    a = np.linspace(0.01, 0.3, 30)
    st = noisy(P * a, 0.003, rng)
    st[a > 0.1] *= 1.2  # large-amplitude departure must be left out by the A* < 0.1 window
    p = an.fit_p(a, st)
    assert within(p, P) and p["n"] == int((a < 0.1).sum())
    assert p["range"]["A_star"][1] < 0.1


def test_k0_k2_k1_from_the_small_amplitude_line(rng):
    a, cp = np.meshgrid(np.linspace(0.01, 0.09, 8), np.array([0.002, 0.005, 0.01, 0.02, 0.05, 0.1]))
    a, cp = a.ravel(), cp.ravel()
    st = noisy(an.st_pressure_prediction(a, cp, P, K0, K2), 0.001, rng)
    p = an._estimate(P, 0.001, 10)  # p known to 0.1 %, as from its own fit
    k = an.fit_pressure(a, st, cp, p)
    assert within(k["k0"], K0) and within(k["k2"], K2) and within(k["k1"], K1)
    assert k["k0"]["n"] == a.size
    g = an.remainder_g(
        a,
        an.st_pressure_prediction(a, cp, P, K0, K2),
        cp,
        0 * a,
        0 * a + 1,
        {"k0": {"value": K0}, "k1": {"value": K1}, "k2": {"value": K2}},
    )
    assert np.abs(g).max() < 1e-12  # the closed form satisfies the quadratic law exactly


def test_k3_and_the_friction_limit(rng):
    alpha = np.repeat([1.0, 2.0, 4.0, 8.0, 16.0], 6)
    re = np.tile(np.geomspace(30, 3e4, 6), 5)
    a = np.full(alpha.shape, 0.025)
    st = noisy(an.st_friction_prediction(a, alpha, re, K1, K2, K3), 0.002, rng)
    k = {"k1": {"value": K1}, "k2": {"value": K2}}
    k3 = an.fit_k3(a, st, alpha, re, k)
    assert within(k3, K3)
    # Friction-dominated limit: tiny amplitude, the closed form tends to 2 sqrt(k3 alpha/3) Re^-1/4.
    st_lim = an.st_friction_prediction(1e-5, 4.0, 100.0, K1, K2, K3)
    assert st_lim == pytest.approx(an.friction_limit(4.0, 100.0, K3), rel=1e-3)


def test_power_law_exponent(rng):
    sw = np.geomspace(10, 1e4, 12)
    re = noisy(0.05 * sw ** (4 / 3), 0.01, rng)
    b = an.fit_power_law(sw, re)
    assert within(b, 4 / 3) and b["stderr"] < 0.01


def test_alpha_crossover_balances_the_two_terms():
    ac = an.alpha_crossover(K1, K2, K3)
    st = float(an.st_friction_prediction(0.2, ac, 3000.0, K1, K2, K3))
    friction = K3 * (4 / 3) * ac / math.sqrt(3000.0)
    assert friction == pytest.approx(K2 * 0.04 + K1 * st * 0.2, rel=1e-9)


def test_too_few_points_is_a_clear_error():
    with pytest.raises(ValueError, match="at least 3 points"):
        an.linear_fit(np.array([1.0, 2.0]), np.array([1.0, 2.0]))


def test_a_fit_through_the_origin_from_fewer_than_three_points_is_refused():
    """One or two points leave no honest standard error: refused, never reported with stderr 0."""
    for n in (1, 2):
        with pytest.raises(ValueError, match="at least 3 points"):
            an.fit_p(np.linspace(0.02, 0.05, n), np.linspace(0.02, 0.05, n))
    est = an.fit_p(np.array([0.02, 0.04, 0.06]), np.array([0.0201, 0.0399, 0.0602]))
    assert est["n"] == 3 and est["stderr"] > 0


def test_pressure_fit_robustness_finds_the_high_leverage_case_and_the_direct_fit_recovers_k(rng):
    """Synthetic Eq. 7 data (known p, k0, k2) plus one case pulled 3 % off at the largest X (small A*,
    large C_P, St close to p A* there): its leverage is the largest, leaving it out moves k0 the most,
    and the direct least-squares fit of Eq. 7 in St recovers k0, k2 within two standard errors from
    the clean data."""
    a, cp = np.meshgrid(np.linspace(0.02, 0.09, 6), np.array([0.003, 0.01, 0.03, 0.1]))
    a, cp = a.ravel(), cp.ravel()
    exact = an.st_pressure_prediction(a, cp, P, K0, K2)
    p = an._estimate(P, 0.0, 10)
    clean = an.pressure_fit_robustness(a, noisy(exact, 0.001, rng), cp, p)
    direct = clean["direct"]
    assert within(direct["k0"], K0) and within(direct["k2"], K2)
    assert direct["rms_relative_error"] < 0.003
    st = exact.copy()
    X = P * cp / (a * (st - P * a))
    worst = int(np.argmax(X))
    st[worst] *= 0.97
    bent = an.pressure_fit_robustness(a, st, cp, p)
    h = [c["h"] for c in bent["leverage"]]
    assert int(np.argmax(h)) == worst and max(h) > 2 * bent["leverage_mean"]
    k0_moves = [abs(c["k0_without"] - an.fit_pressure(a, st, cp, p)["k0"]["value"]) for c in bent["leverage"]]
    assert int(np.argmax(k0_moves)) == worst
    assert bent["leave_one_out"]["k0"]["jackknife_stderr"] > 0


def test_k3_from_the_friction_dominated_cases_ignores_the_vortex_dominated_ones(rng):
    """Cases made with the full law (K1, K2, K3): the friction-dominated ones (vortex part under 10 %
    of St^2) obey St^2 = k3 (4/3) alpha / sqrt(Re) up to that part, so the through-origin fit on them
    is within 10 % of K3, and it uses exactly those (leaving out, e.g., A* = 0.2 at high Re)."""
    alpha = np.repeat([1.0, 2.0, 4.0, 8.0, 16.0], 8)
    re = np.tile(np.geomspace(10, 1e4, 4), 10)
    a = np.tile(np.repeat([0.025, 0.2], 4), 5)
    st = an.st_friction_prediction(a, alpha, re, K1, K2, K3)
    k = {"k1": {"value": K1}, "k2": {"value": K2}}
    k3 = an.fit_k3_dominated(a, st, alpha, re, k)
    assert k3["value"] == pytest.approx(K3, rel=0.1)
    dominated = np.abs(K2 * a**2 + K1 * st * a) < 0.1 * st**2
    assert k3["n"] == int(dominated.sum()) and 3 <= k3["n"] < a.size
    assert not dominated[(a == 0.2) & (re == re.max())].any()


def test_a_pressure_drag_only_sweep_says_why_nothing_is_fitted():
    # `sweep pressure-drag --quick` printed an empty table and "p: not fitted (... got 0)": the
    # pressure-drag laws need p, which only vortex-drag cases give. The note says so.
    def case(a, cp):
        st = 1.0 * a + 2.0 * cp
        spec = {"drag": {"cp": cp, "alpha": 0.0}}
        return {
            "converged": True,
            "St": st,
            "A_star": a,
            "Re": 1e5,
            "Sw": 1e6,
            "spec": spec,
            "study": "pressure-drag",
        }

    fit = an.fit_cases([case(a, cp) for a in (0.02, 0.05, 0.08) for cp in (0.003, 0.03)])
    assert "p" not in fit and "k0" not in fit
    (note,) = [n for n in fit["notes"] if n.startswith("p:")]
    assert "no vortex-drag cases" in note and "k0, k1 and k2 need p" in note
