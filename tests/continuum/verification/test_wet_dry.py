"""Wet/dry fronts over topography against exact answers and SWASHES (an independent program)."""
import math

import numpy as np
import pytest

from continuum.cases.initial import thacker_state
from continuum.core.riemann import SOLVERS
from continuum.verification import wet_dry
from continuum.verification.exact import DryBedStepRiemann, ExactRiemann
from continuum.verification.swashes_oracle import THACKER, swashes_solution

SCHEMES = [(s, o) for s in SOLVERS for o in (1, 2)]
G = 9.81


@pytest.mark.parametrize("solver,order", SCHEMES)
@pytest.mark.parametrize("precision,tol", [("float64", 1e-13), ("float32", 1e-6)])
def test_lakes_against_a_dry_step_and_around_an_emerged_bump_stay_at_rest(solver, order, precision, tol):
    df = wet_dry.lake_at_rest_wet_dry(cells=100, schemes=[(solver, order)], precisions=(precision,), t_end=2.0)
    assert (df.Linf_u < tol).all(), df.to_string()
    assert (df.Linf_dh < tol).all(), df.to_string()
    # SWASHES prints 7 significant digits: its lake is 0.1 m deep to 1e-8 m
    assert (df.dropna().Linf_h_vs_swashes < 1e-8 + tol).all(), df.to_string()
    assert (df.mass_error < 1e-6 if precision == "float32" else df.mass_error < 1e-14).all()


def test_thacker_state_matches_swashes():
    ref = swashes_solution(THACKER, 200)
    period = wet_dry.thacker_period()
    assert ref.t == pytest.approx(5 * period, rel=1e-5)
    h, u, b = thacker_state(ref.x, 5 * period, G)
    np.testing.assert_allclose(b, ref.b, atol=1e-6)
    np.testing.assert_allclose(h, ref.h, atol=1e-6)


def test_thacker_moving_shoreline_converges_at_the_schemes_orders():
    """Five periods of Thacker's oscillating lake against SWASHES at 200, 400, 800 cells."""
    df = wet_dry.thacker_errors((200, 400, 800), schemes=[(s, 2) for s in SOLVERS])
    df1 = wet_dry.thacker_errors((200, 400), schemes=[(s, 1) for s in SOLVERS])
    finest = df[df.cells == 800]
    assert (finest.observed_order > 1.7).all(), df.to_string()
    assert (finest.L1_h < 1e-3).all(), df.to_string()            # m^2, lake 0.67 m^2
    assert (df1[df1.cells == 400].observed_order > 0.9).all(), df1.to_string()
    assert (df.mass_error < 1e-13).all() and (df1.mass_error < 1e-13).all()


def test_dry_bed_step_solution_keeps_discharge_and_energy_across_the_step():
    for step in (0.2, -0.2):
        ex = DryBedStepRiemann(1.0, step)
        (h1, u1), (h2, u2) = ex.states()
        assert h1 * u1 == pytest.approx(h2 * u2, rel=1e-12)
        assert 0.5 * u1 ** 2 + G * h1 == pytest.approx(0.5 * u2 ** 2 + G * (h2 + step), rel=1e-12)
        assert u2 >= math.sqrt(G * h2) * (1 - 1e-9)       # the fan into the dry bed starts at speed >= 0


def test_dry_bed_step_of_zero_height_is_ritters_dam_break():
    x = np.linspace(-3.0, 3.0, 301)
    h, u = DryBedStepRiemann(1.0, 0.0).sample(x, 0.5)
    h_ref, u_ref = ExactRiemann(1.0, 0.0, 0.0, 0.0, g=G).sample(x, 0.5)
    np.testing.assert_allclose(h, h_ref, atol=1e-12)
    np.testing.assert_allclose(u, u_ref, atol=1e-12)


def test_dam_break_onto_a_dry_bed_over_a_step_approaches_the_exact_solution():
    df = wet_dry.dry_bed_step_errors((200, 800))
    piv = df.pivot_table(index=["solver", "order"], columns="cells", values="L1_h")
    first, second = piv.xs(1, level="order"), piv.xs(2, level="order")
    assert (first[800] < 0.5 * first[200]).all(), piv.to_string()
    # second order stalls near 0.02 m^2: its depth at the step's foot is 1.7 % too deep (docs,
    # continuum-core.md, "Known limits"); the error still falls and stays below first order's
    assert (second[800] < 0.9 * second[200]).all(), piv.to_string()
    assert (piv[800] < 0.04).all(), piv.to_string()      # m^2 over 10 m, from a 1 m dam
    assert df.mass_error.max() < 1e-13


@pytest.mark.parametrize("case", wet_dry.SWASHES_RIEMANN, ids=lambda c: c.name.split(" ")[0])
def test_swashes_dam_breaks_converge(case):
    df = wet_dry.swashes_errors((200, 800), cases=[case])
    piv = df.pivot_table(index=["solver", "order"], columns="cells", values="L1_h")
    # L1 errors at least halve from 200 to 800 cells (order >= 0.5; measured 0.6-1.1)
    assert (piv[800] < 0.5 * piv[200]).all(), piv.to_string()
    assert df.mass_error.max() < 1e-13
