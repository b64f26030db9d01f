"""The granular DOT Osher solver's |A| against numpy's eigen-decomposition, and how often it
falls back (conditioning, momentum reversal) on realistic states."""
from pathlib import Path

import numpy as np
import pytest

from continuum.cases.case import Case
from continuum.core.solver import State, solve
from continuum.models.granular import P_CSTAR, primitive
from continuum.models.granular_waves import abs_matrix_times, eigensystem, jacobian
from continuum.verification.osher_fallbacks import path_fallbacks

CASES = Path(__file__).resolve().parents[3] / "cases"


@pytest.fixture(scope="module")
def dam_break_states():
    """Moving states of the thesis dam break (coarse, Osher), with its kernel parameters."""
    import tomllib
    data = tomllib.loads((CASES / "granular_dam_break.toml").read_text())
    data["grid"]["cells"] = 60
    data["numerics"].update(solver="osher", order=1)
    data["run"].update(t_end=0.3, snapshots=6)
    case = Case.from_dict(data)
    sol = solve(case)
    state = State(case)
    qs = []
    for k in range(1, len(sol.t)):
        prim = {n: sol.fields[n][k] for n in ("h", "U", "z_b", "C")}
        q = case.spec.to_conserved(prim, state.p)
        qs.append(q[q[:, 2] != 0.0])
    qs = np.concatenate(qs)
    assert len(qs) > 50
    p = state.kernel_p[:22] + (1.0, 0.0)   # width 1, rigid base at z = 0
    return qs, p


def _numpy_abs(q, p, e):
    a = np.zeros((3, 3))
    jacobian(q, p, a)
    lam, r = np.linalg.eig(a)
    return (r @ np.diag(np.abs(lam)) @ np.linalg.solve(r, e)).real, np.linalg.cond(r)


def test_abs_matrix_equals_numpy_eigendecomposition(dam_break_states):
    qs, p = dam_break_states
    rng = np.random.default_rng(1)
    checked = 0
    worst = 0.0
    for q in qs[rng.choice(len(qs), size=min(200, len(qs)), replace=False)]:
        q = tuple(float(v) for v in q)
        ok, lam, v, w, det, cond = eigensystem(q, p)
        if not ok:
            continue
        e = 0.05 * np.abs(np.array(q)) * rng.standard_normal(3) + 1e-12
        ref, cond_np = _numpy_abs(q, p, e)
        assert cond_np <= cond * (1 + 1e-6)           # the Frobenius estimate bounds the 2-norm one
        got = np.array(abs_matrix_times(q, tuple(e), 0.0, p))
        worst = max(worst, np.linalg.norm(got - ref) / np.linalg.norm(ref))
        checked += 1
    assert checked >= 50
    assert worst <= 1e-8, worst


def test_fallback_fraction_on_realistic_5_percent_jumps_below_1_percent(dam_break_states):
    """Jumps of up to 5 % in every conserved component, and jumps of up to 5 % in the flowing
    layer's invariants (M = C* Q2 - Q1, Q3) with a bed step of up to 5 % of h."""
    qs, p = dam_break_states
    cs = p[P_CSTAR]
    rng = np.random.default_rng(2)
    evaluations = fallbacks = 0
    for q in qs:
        h = primitive(tuple(q), p)[0]
        m = cs * q[1] - q[0]
        for _ in range(5):
            d = 0.05 * rng.uniform(-1.0, 1.0, 3)
            for dq in (0.05 * np.abs(q) * rng.uniform(-1.0, 1.0, 3),
                       np.array([cs * d[1] * h - d[0] * m, d[1] * h, d[2] * q[2]])):
                rev, complex_, ill = path_fallbacks(q - 0.5 * dq, q + 0.5 * dq, p)
                fallbacks += 3 if rev else complex_ + ill
                evaluations += 3
    assert fallbacks / evaluations < 0.01, (fallbacks, evaluations)


def test_sanity_resting_deposit_gets_no_dissipation_from_its_bed_step(dam_break_states):
    """At rest the bed step b (C*, 1, 0) is the stationary field: |A| of it is exactly zero."""
    qs, p = dam_break_states
    q = (float(qs[0][0]), float(qs[0][1]), 0.0)
    b = 0.01
    dq = (p[1] * b, b, 0.0)
    assert abs_matrix_times(q, dq, b, p) == (0.0, 0.0, 0.0)


def test_fallbacks_on_solved_stress_states_and_thesis_cases_below_1_percent():
    """The counts `granflow continuum verify` reports (quick set). With the norm test instead of
    the conditioning test the same runs fell back at 12 % of the interfaces (80 % in the
    periodic uniform inflow)."""
    from continuum.verification.osher_fallbacks import osher_fallbacks, osher_section

    df = osher_fallbacks(quick=True)
    total = df.set_index("run").loc["total"]
    thesis = df.set_index("run").loc["total, thesis cases"]
    assert total.interfaces > 4000
    assert total.any_fallback_fraction < 0.01
    assert thesis.any_fallback_fraction < 0.01
    assert "Granular DOT Osher" in osher_section(df)
