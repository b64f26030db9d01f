"""Static and dynamic friction, and the friction's time integration, against answers from
outside the code: the Coulomb yield test on a pile, the ODE of a uniform flow (scipy)."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from continuum.cases.case import Case
from continuum.core.riemann import SOLVERS
from continuum.core.solver import solve
from continuum.errors import CaseError
from continuum.verification.granular_friction import (
    decelerating_case,
    decelerating_flow_errors,
    decelerating_ode,
    smooth_periodic_convergence,
)

ROOT = Path(__file__).resolve().parents[3]


def _pile(solver, order, flank=22.0, phi_start=25.0):
    case = Case.from_toml(ROOT / "cases" / "granular_pile_between_angles.toml")
    params = dict(case.parameters, phi_start=phi_start)
    case = dataclasses.replace(case, parameters=params,
                               initial=dict(case.initial, flank_angle=flank),
                               numerics=dataclasses.replace(case.numerics, solver=solver, order=order))
    return solve(case)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("order", (1, 2))
def test_pile_between_stop_and_start_angles_stays_exactly_at_rest(solver, order):
    """tan 22.8 deg = 0.4204 lies between sin 20 deg = 0.342 (dynamic) and sin 25 deg = 0.4226
    (static): the Coulomb yield test holds to within 0.5 % of its threshold."""
    sol = _pile(solver, order, flank=22.8)
    assert np.abs(sol.fields["U"]).max() == 0.0
    assert np.abs(sol.fields["eta"] - sol.fields["eta"][0]).max() <= 1e-13


@pytest.mark.parametrize("order", (1, 2))
def test_pile_steeper_than_the_start_angle_fails(order):
    """The same material with 23.2 deg flanks (tan 23.2 = 0.4286 > sin 25 by 1.4 %), and the 22 deg
    pile of a material without hysteresis (phi_start = phi = 20 deg): both fail."""
    for flank, phi_start in ((23.2, 25.0), (22.0, 0.0)):
        sol = _pile("hllem", order, flank=flank, phi_start=phi_start)
        assert np.abs(sol.fields["U"]).max() > 1e-2, (flank, phi_start)
        assert sol.conservation_error["Q1"] < 1e-12


def _between(order, u0, t_end=0.1):
    """A uniform flow 5 cm deep on a 22 deg bed (sin 22 = 0.375, between sin 20 and sin 25)."""
    return decelerating_case(0.4, order, t_end=t_end, slope_deg=22.0, u=u0, phi_start=25.0)


@pytest.mark.parametrize("order", (1, 2))
def test_flow_between_the_angles_keeps_flowing_as_the_ode_says(order):
    """Flowing on a slope steeper than the stop angle, it accelerates: U(t) against the ODE
    dQ3/dt = g W (sin 22 - sin 20) solved by scipy."""
    case = _between(order, 0.5)
    sol = solve(case)
    u_ode = decelerating_ode(case)
    assert u_ode > 0.5
    np.testing.assert_allclose(sol.final("U"), u_ode, rtol=2e-3 if order == 1 else 2e-5)


@pytest.mark.parametrize("order", (1, 2))
def test_rest_between_the_angles_stays_at_rest(order):
    """The same bed and material at rest (a resting layer over a bed at 22 deg): no start."""
    case = _between(order, 0.0)
    sol = solve(case)
    assert np.abs(sol.fields["U"]).max() == 0.0
    assert np.abs(sol.fields["eta"] - sol.fields["eta"][0]).max() <= 1e-15   # m, round-off


def test_second_order_friction_matches_the_ode_at_order_two_in_dt():
    """Uniform flow decelerating on a 10 deg bed with phi = 20 deg; CFL 0.8 to 0.1 at a fixed grid."""
    t = decelerating_flow_errors(cfls=(0.8, 0.4, 0.2), orders=(1, 2))
    o1 = t[t.order == 1].observed_order.dropna()
    o2 = t[t.order == 2].observed_order.dropna()
    # first order approaches 1 from below at these steps (0.89, 0.94 with the default alpha(C))
    assert (o1 > 0.85).all() and (o1 < 1.2).all()
    assert (o2 > 1.9).all()
    assert t[t.order == 2].error_U_m_s.iloc[0] < 2e-6      # m/s, at CFL 0.8 (U = 0.48 m/s)


def test_second_order_on_an_inclined_plane_matches_the_ode_at_order_two_in_dt():
    """The same flow on a plane inclined at 10 deg over a flat bed (gravity along the plane a
    source beside the friction): order 2 in dt at second order, 1 at first (the backward Euler
    net force; before the midpoint rule second order was first order here too, 4.5e-5 m/s at
    CFL 0.8)."""
    t = decelerating_flow_errors(cfls=(0.8, 0.4, 0.2), orders=(1, 2), plane=True)
    o1 = t[t.order == 1].observed_order.dropna()
    o2 = t[t.order == 2].observed_order.dropna()
    assert (o1 > 0.9).all() and (o1 < 1.1).all()
    assert (o2 > 1.9).all()
    assert t[t.order == 2].error_U_m_s.iloc[0] < 1e-6      # m/s, at CFL 0.8 (U = 0.49 m/s)


def test_smooth_periodic_flow_with_friction_converges_at_second_order():
    t = smooth_periodic_convergence(cells=(50, 100, 200, 400), orders=(2,))
    assert t.observed_order.dropna().iloc[-1] >= 1.8


def test_inclined_dam_break_matches_mangeney_heinrich_roche_within_two_percent():
    """Compact material on a rigid plane at 30 deg, mu = sin 20 deg: the exact Savage-Hutter dam
    break of Mangeney, Heinrich & Roche (2000) at t = 0.5 s; relative L1 of h at 800 cells."""
    from continuum.verification.granular_friction import mangeney_errors

    t = mangeney_errors(cells=(800,), orders=(1, 2))
    assert (t.relative_L1_h < 0.02).all(), t
    assert (t.relative_L1_hU < 0.02).all(), t
    assert (t.solid_mass_error < 1e-12).all()


def test_plane_angle_out_of_range_is_refused():
    from continuum.errors import CaseError
    from continuum.verification.granular_friction import mangeney_case

    case = mangeney_case(50)
    with pytest.raises(CaseError, match="plane_angle"):
        Case.from_dict({**case.source, "parameters": {**case.source["parameters"], "plane_angle": 75.0}})


def test_start_angle_below_the_stop_angle_is_refused():
    from continuum.errors import CaseError

    with pytest.raises(CaseError, match="parameters.phi_start = 15.0 deg must lie in \\[phi, 90\\)"):
        decelerating_case(0.4, 1, phi_start=15.0)


@pytest.mark.parametrize("order", (1, 2))
@pytest.mark.parametrize("h0, speeds_up", [(0.010, False), (0.050, True)], ids=["thinner than h_stop", "thicker"])
def test_depth_dependent_friction_stops_thin_layers_as_the_ode_says(order, h0, speeds_up):
    """With a stop depth L = 20 grains (15 mm), mu(h) = sin 20 + (sin 25 - sin 20) L / (L + h) on a
    22 deg bed (sin 22 between the two) gives h_stop = L (sin 25 - sin 22) / (sin 22 - sin 20)
    = 22 mm: a 10 mm layer loses momentum and a 50 mm one gains it, and U follows the scipy ODE
    of dQ3/dt = g W (sin 22 - mu(h(Q3))) (U itself may rise as a layer thins on the closure), at
    the scheme's order in dt (CFL 0.4 and 0.2 at a fixed grid; measured: order 1 errors 3.8e-3,
    2.0e-3 for the thin layer, order 2 2.5e-8, 6.3e-9)."""
    from continuum.models.registry import shape_factor

    errors = []
    for cfl in (0.4, 0.2):
        case = decelerating_case(cfl, order, t_end=0.05, slope_deg=22.0, h=h0, u=0.5, phi_start=25.0,
                                 stop_depth=20.0)
        sol = solve(case)
        p = case.spec.param_vector(case.parameter_values)
        f = sol.fields
        q3 = shape_factor(f["C"], p) * f["C"] * f["h"] * f["U"]
        assert (q3[-1].mean() > q3[0].mean()) == speeds_up
        u_ode = decelerating_ode(case)
        errors.append(float(np.abs(sol.final("U") - u_ode).max() / u_ode))
    observed = np.log2(errors[0] / errors[1])
    assert errors[1] < (5e-3 if order == 1 else 1e-7), errors
    assert abs(observed - order) < 0.25, (errors, observed)


def test_bad_stop_depth_is_refused_in_one_line():
    with pytest.raises(CaseError, match=r"^parameters\.stop_depth = -1\.0 grain diameters is outside the allowed range"):
        decelerating_case(0.4, 1, stop_depth=-1.0)
