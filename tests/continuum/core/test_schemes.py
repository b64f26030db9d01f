"""The finite volume core on shallow water, parametrized over every solver and order."""
import numpy as np
import pytest

from continuum.verification import shallow_water as verify
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve

SCHEMES = [(s, o) for s in SOLVERS for o in (1, 2)]


@pytest.mark.parametrize("solver,order", SCHEMES)
@pytest.mark.parametrize("precision,tol", [("float64", 1e-13), ("float32", 2e-6)])
def test_lake_at_rest_is_kept_to_round_off(solver, order, precision, tol):
    sol = solve(verify.leveque_case(0.0, 200, solver, order, precision=precision, t_end=0.2))
    assert np.abs(sol.fields["u"]).max() < tol
    assert np.abs(sol.fields["eta"] - 1.0).max() < tol


@pytest.mark.parametrize("solver,order", SCHEMES)
@pytest.mark.parametrize("problem", verify.RIEMANN_PROBLEMS, ids=lambda p: p.name.split(" (")[0])
def test_riemann_problems_converge_to_the_exact_solution(solver, order, problem):
    errors = verify.riemann_errors((100, 400), problems=[problem], schemes=[(solver, order)])
    e100, e400 = errors.sort_values("cells").L1_h.to_numpy()
    assert e400 < 0.6 * e100, f"L1 error did not fall with resolution: {e100:.3g} -> {e400:.3g}"
    assert e400 < 0.2  # m^2, over domains of 10 to 20 m with unit depths
    assert errors.mass_error.max() < 1e-12


@pytest.mark.parametrize("solver,order", SCHEMES)
def test_convergence_order_on_a_smooth_simple_wave(solver, order):
    df = verify.smooth_convergence((100, 200, 400), schemes=[(solver, order)])
    observed = df.sort_values("cells").observed_order.iloc[-1]
    assert observed >= (1.9 if order == 2 else 0.95), f"observed order {observed:.3f}"


@pytest.mark.parametrize("solver", SOLVERS)
def test_sanity_leveque_perturbation_matches_a_fine_run(solver):
    """Sanity check only (the code against its own fine run; no exact answer exists for the
    moving perturbation). The bump's exact answers are the lakes at rest (above and
    tests/continuum/verification/test_wet_dry.py)."""
    df = verify.leveque_errors(cells=200, reference_cells=1600, schemes=[(solver, 2)])
    # L1 error of eta, relative to the perturbation's own size (eps times its width 0.1)
    assert (df.L1_eta_relative_to_eps < 0.3).all(), df.to_string()


def test_second_order_beats_first_order_on_every_riemann_problem():
    errors = verify.riemann_errors((400,), schemes=[("hllem", 1), ("hllem", 2)])
    piv = errors.pivot_table(index="problem", columns="order", values="L1_h")
    assert (piv[2] < piv[1]).all()
