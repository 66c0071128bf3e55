"""studies.figures: the sweep figures from synthetic cases of the three studies (no simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexswim.fmu.studies.figures import sweep_figures
from flexswim.fmu.studies.fits import st_pressure_prediction

PNG = b"\x89PNG\r\n\x1a\n"
ALL = [
    "st_vs_sw.png",
    "st_vs_astar.png",
    "st_vs_astar_cp.png",
    "st_map.png",
    "linearised.png",
    "g_over_st2.png",
    "re_vs_sw.png",
    "collapse.png",
]
P, K0, K2 = 1.1, 0.8, 0.35


def case(study, a_star, st, sw, re=None, cp=0.0, alpha=0.0, converged=True):
    """A case result as a sweep writes it: L = 1 m, f = 1 Hz, nu from Sw = 2 pi f A L / nu."""
    length, f = 1.0, 1.0
    amplitude = a_star * length
    nu = 2 * math.pi * f * amplitude * length / sw
    u = f * amplitude / st if st else None
    if re is None and u is not None:
        re = u * length / nu
    return {
        "study": study,
        "St": st,
        "Re": re,
        "Sw": sw,
        "A_star": a_star,
        "U": u,
        "converged": converged,
        "failure": None if converged else "diverged",
        "spec": {
            "drag": {"cp": cp, "alpha": alpha},
            "body": {"length": length, "mass": 1.0},
            "gait": {"amplitude": amplitude, "frequency": f},
            "fluid": {"viscosity": nu, "density": 1000.0},
        },
    }


def synthetic_cases() -> list[dict]:
    cases = [
        case("vortex-drag", a, P * a, sw) for a in (0.025, 0.05, 0.075) for sw in (1e3, 1e4)
    ]  # 6 cases, St = p A*
    for a in (0.025, 0.05, 0.075, 0.2):  # 12 cases on the closed form
        for cp in (0.01, 0.03, 0.1):
            st = float(st_pressure_prediction(a, cp, P, K0, K2))
            cases.append(case("pressure-drag", a, st, 1e4, cp=cp))
    for alpha, a in ((0.5, 0.025), (2.0, 0.2)):  # 10 cases, Re = 0.05 Sw^(4/3)
        for sw in np.geomspace(1e3, 1e5, 5):
            re = 0.05 * sw ** (4 / 3)
            st = P * a + 0.5 * math.sqrt(4 / 3 * alpha) * re**-0.25
            cases.append(case("skin-friction", a, st, float(sw), re=re, alpha=alpha))
    cases.append(case("pressure-drag", 0.05, None, 1e4, cp=0.03, converged=False))  # failed: ignored
    nan_case = case("pressure-drag", 0.05, 0.1, 1e4, cp=0.03)
    nan_case["St"], nan_case["A_star"] = math.nan, None  # converged but unusable: left out
    cases.append(nan_case)
    return cases


def estimate(value, stderr, n):
    return {"value": value, "stderr": stderr, "n": n, "range": {}}


FIT = {
    "p": estimate(P, 0.01, 6),
    "k0": estimate(K0, 0.02, 9),
    "k2": estimate(K2, 0.03, 9),
    "k1": estimate(P - K2 / P, 0.03, 9),
    "re_sw_exponent": [
        {"alpha": 0.5, "A_star": 0.025, "value": 1.333, "stderr": 0.001, "n": 5},
        {"alpha": 2.0, "A_star": 0.2, "value": 1.333, "stderr": 0.001, "n": 5},
    ],
}


def check_png(path):
    assert path.is_file()
    data = path.read_bytes()
    assert data[:8] == PNG
    assert len(data) > 10_000, f"{path.name} is only {len(data)} bytes"


def test_all_figures_written(tmp_path):
    out = tmp_path / "figs"
    paths = sweep_figures(synthetic_cases(), FIT, out)
    assert sorted(p.name for p in paths) == sorted(ALL)
    for name in ALL:
        check_png(out / name)
    assert sorted(p.name for p in out.iterdir()) == sorted(ALL)


def test_vortex_only_and_empty_fit(tmp_path):
    cases = [c for c in synthetic_cases() if c["study"] == "vortex-drag"]
    paths = sweep_figures(cases, {}, tmp_path)
    assert sorted(p.name for p in paths) == ["st_vs_astar.png", "st_vs_sw.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["st_vs_astar.png", "st_vs_sw.png"]
    for p in paths:
        check_png(p)


def test_unlabelled_cases_classified_by_drag(tmp_path):
    cases = synthetic_cases()
    for c in cases:
        del c["study"]
    paths = sweep_figures(cases, FIT, tmp_path)
    assert sorted(p.name for p in paths) == sorted(ALL)


def test_a_mixed_case_is_in_the_same_study_in_the_table_the_fits_and_the_figures(tmp_path):
    """One classification (presets.classify / study_of): a case with both C_P > 0 and alpha > 0 is
    "mixed" in the sweep table (cases.csv), left out of every study's fit, and drawn in no study's
    figures; the other cases are drawn in exactly the study the table gives them."""
    import csv

    from flexswim.fmu.model.schema import Spec
    from flexswim.fmu.studies.figures import study_tables
    from flexswim.fmu.studies.fits import fit_cases
    from flexswim.fmu.studies.sweep import assemble_cases, write_outputs

    drags = [(0.0, 0.0), (0.01, 0.0), (0.0, 4.0), (0.01, 4.0), (0.03, 0.0), (0.0, 1.0)]
    specs = [(None, Spec.model_validate({"drag": {"cp": cp, "alpha": al}})) for cp, al in drags]
    results = [
        {"St": 0.2 + 0.01 * i, "Re": 1e5, "Sw": 1e6, "A_star": 0.2, "U": 1.0, "converged": True}
        for i in range(len(specs))
    ]
    cases = assemble_cases(specs, results)
    write_outputs({"cases": cases, "fit": fit_cases(cases)}, tmp_path, figures=False)
    with (tmp_path / "cases.csv").open() as fh:
        table = [row["study"] for row in csv.DictReader(fh)]
    assert table == [
        "vortex-drag",
        "pressure-drag",
        "skin-friction",
        "mixed",
        "pressure-drag",
        "skin-friction",
    ]
    drawn = {study: sorted(cols["St"].round(6)) for study, cols in study_tables(cases).items()}
    for study, sts in drawn.items():
        assert sts == sorted(round(c["St"], 6) for c, s in zip(cases, table, strict=True) if s == study)
    assert all(round(cases[3]["St"], 6) not in sts for sts in drawn.values())
    # The fits select each study by the same label: the mixed case is in none of them.
    from flexswim.fmu.studies.fits import fit_columns
    from flexswim.fmu.studies.presets import STUDIES

    labels = list(fit_columns(cases)["study"])
    assert labels == table and sum(label in STUDIES for label in labels) == len(cases) - 1


def _drawn(monkeypatch):
    """The figures sweep_figures saves, as {name: (figure, note)} (matplotlib objects to inspect)."""
    from flexswim.fmu.studies import figures

    seen = {}
    save = figures._save

    def keep(fig, out_dir, name, legend=True, note=""):
        path = save(fig, out_dir, name, legend, note)  # saved: the tick labels as drawn
        seen[name] = (fig, note, [t.get_text() for t in fig.axes[0].get_xticklabels() if t.get_text()])
        return path

    monkeypatch.setattr(figures, "_save", keep)
    return seen


def test_the_figures_mark_what_they_leave_out_and_interpolate_only_a_grid(monkeypatch, tmp_path):
    from matplotlib.tri import TriContourSet

    seen = _drawn(monkeypatch)
    vortex = [case("vortex-drag", a, P * a, 10 ** (2 + 10 * a)) for a in (0.02, 0.05, 0.08, 0.2, 0.3)]
    vortex.append(case("vortex-drag", 0.25, 0.3, 1e7, converged=False))
    six = [case("pressure-drag", a, 0.3, 1e5, cp=c) for a in (0.05, 0.1) for c in (0.001, 0.01, 0.1)]
    sweep_figures(vortex + six, {"p": {"value": P, "stderr": 0.01, "n": 3}}, tmp_path)
    # The unconverged case is counted beneath the vortex-drag figures; the cases outside the fit of p
    # (A* >= 0.1) are drawn hollow, and named so.
    fig, note, _ = seen["st_vs_astar.png"]
    assert note == "1 of the study's 6 cases not shown: not converged or without St"
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert "simulations (not in the fit)" in labels and "simulations (fitted: A* < 0.1)" in labels
    # Six cases on two amplitudes: dots labelled with their St, no contours drawn between them.
    fig, note, _ = seen["st_map.png"]
    ax = fig.axes[0]
    assert note == "" and not any(isinstance(c, TriContourSet) for c in ax.collections)
    assert sorted(t.get_text() for t in ax.texts) == ["0.3"] * 6
    # Sw over six decades: every tick in one style, 10^k.
    _, _, ticks = seen["st_vs_sw.png"]
    assert ticks and all(t.startswith("$10^{") for t in ticks), ticks


def test_the_master_curve_is_eq_11_on_the_collapse_axes():
    """figures.master_curve is Eq. 11 divided by A*^2: it equals fits.st_friction_prediction / A* for
    any A* and alpha (the same closed form), starts at p where k1 = p - k2 / p, and tends to the
    friction limit sqrt(k3) x."""
    from flexswim.fmu.studies.figures import master_curve
    from flexswim.fmu.studies.fits import st_friction_prediction

    k1, k2, k3 = P - K2 / P, K2, 0.9
    for a, alpha, re in ((0.025, 1.0, 30.0), (0.2, 16.0, 3000.0), (0.1, 4.0, 1e5)):
        x = math.sqrt(4 / 3) * math.sqrt(alpha) * re**-0.25 / a
        st = float(st_friction_prediction(a, alpha, re, k1, k2, k3))
        assert float(master_curve(x, k1, k2, k3)) == pytest.approx(st / a, rel=1e-12)
    assert float(master_curve(0.0, k1, k2, k3)) == pytest.approx(P, rel=1e-12)
    assert float(master_curve(1e6, k1, k2, k3)) == pytest.approx(math.sqrt(k3) * 1e6, rel=1e-6)


def test_the_collapse_draws_unconverged_cases_hollow_and_the_master_curve(monkeypatch, tmp_path):
    seen = _drawn(monkeypatch)
    cases = [c for c in synthetic_cases() if c["study"] == "skin-friction"]
    cases[0]["converged"], cases[0]["failure"] = False, "stationary but noisy"
    cases.append(case("skin-friction", 0.025, None, 1e4, alpha=1.0, converged=False))  # no St: not drawn
    fit = FIT | {"k3": estimate(1.0, 0.01, 9), "k3_all_cases": estimate(1.02, 0.01, 9)}
    sweep_figures(cases, fit, tmp_path)
    fig, note, _ = seen["collapse.png"]
    assert note == (
        "1 of the study's 11 cases did not converge: hollow, not fitted; "
        "1 without a finite St and Re not shown"
    )
    ax = fig.axes[0]
    hollow = [ln for ln in ax.lines if ln.get_xdata().size and ln.get_markerfacecolor() == "none"]
    assert [ln.get_xdata().size for ln in hollow] == [1]
    labels = ax.get_legend_handles_labels()[1]
    assert "Eq. 11, k3 = 1.020 ± 0.010 (all)" in labels and "limit √k3 x, k3 = 1.000 ± 0.010" in labels
    assert {"A* = 0.025", "A* = 0.2", "not converged"} <= set(labels)
