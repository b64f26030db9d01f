"""Riemann solvers: consistency and agreement, parametrized over the registry."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from continuum.models import model_table as mt
from continuum.core.riemann import SOLVERS, fluctuations, path_jump
from continuum.models.registry import SHALLOW_WATER, _sw_params

P = tuple(float(v) for v in _sw_params(SHALLOW_WATER.defaults))   # the kernels take a tuple
SW = mt.SHALLOW_WATER


def _fl(solver, ql, qr):
    dm, dp, s = fluctuations(SOLVERS[solver].solver_id, SW, tuple(map(float, ql)), tuple(map(float, qr)), P)
    return np.array(dm), np.array(dp), s


def _adq(ql, qr):
    return np.array(path_jump(SW, tuple(map(float, ql)), tuple(map(float, qr)), P))


wet = st.tuples(st.floats(0.01, 10.0), st.floats(-5.0, 5.0), st.floats(-1.0, 1.0))


@pytest.mark.parametrize("solver", SOLVERS)
@settings(max_examples=60, deadline=None)
@given(ql=wet, qr=wet)
def test_sanity_fluctuations_sum_to_the_path_jump_on_a_flat_bed(solver, ql, qr):
    """Cheap sanity check (true by construction): on a flat bed D- + D+ is the path jump."""
    ql = (ql[0], ql[0] * ql[1], ql[2])
    qr = (qr[0], qr[0] * qr[1], ql[2])
    dm, dp, s = _fl(solver, ql, qr)
    np.testing.assert_allclose(dm + dp, _adq(ql, qr), rtol=1e-10, atol=1e-10)
    assert np.isfinite(s) and s >= 0


@pytest.mark.parametrize("solver", SOLVERS)
@settings(max_examples=60, deadline=None)
@given(ql=wet, qr=wet)
def test_sanity_bed_step_keeps_one_mass_flux_per_face(solver, ql, qr):
    """Cheap sanity check: across a bed step the mass fluctuations add up to the discharge
    jump and the bed is never changed."""
    ql = (ql[0], ql[0] * ql[1], ql[2])
    qr = (qr[0], qr[0] * qr[1], qr[2])
    dm, dp, _ = _fl(solver, ql, qr)
    assert dm[0] + dp[0] == pytest.approx(qr[1] - ql[1], rel=1e-10, abs=1e-10)
    assert dm[2] == 0.0 and dp[2] == 0.0


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_bed_step_as_high_as_a_nearly_still_depth_does_not_divide_by_zero(solver):
    """The example hypothesis found (CI, 2026-12-15): 0.25 m of water with hu = 3.5e-162 next
    to a bed 0.25 m higher. Climbing it leaves no energy, and d^2 underflowed to 0 (0/0 in
    the climb's Newton step); the climb is refused and the state is moved hydrostatically."""
    ql, qr = (1.0, 0.0, 0.25), (0.25, 3.530633713779934e-162, 0.0)
    dm, dp, s = _fl(solver, ql, qr)
    assert np.all(np.isfinite(dm)) and np.all(np.isfinite(dp)) and np.isfinite(s)
    assert dm[0] + dp[0] == pytest.approx(qr[1] - ql[1], abs=1e-10)
    assert dm[2] == 0.0 and dp[2] == 0.0


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("h_l,u_l,step", [(1.0, 0.5, 0.2), (2.0, 1.0, 0.5), (1.0, -0.8, 0.1), (0.7, 0.3, -0.2)])
def test_steady_subcritical_flow_over_a_step_gives_no_fluctuation(solver, h_l, u_l, step):
    """The exact stationary wave of a bed step (same discharge and energy on both sides,
    the subcritical root found here by scipy) is a steady state of every solver."""
    from scipy.optimize import brentq

    g = P[0]
    q = h_l * u_l
    energy = 0.5 * u_l ** 2 + g * h_l - g * step
    h_crit = (q * q / g) ** (1.0 / 3.0)
    h_r = brentq(lambda h: 0.5 * q * q / (h * h) + g * h - energy, h_crit, energy / g, xtol=1e-15, rtol=1e-15)
    dm, dp, _ = _fl(solver, (h_l, q, 0.0), (h_r, q, step))
    np.testing.assert_allclose(dm, 0.0, atol=1e-12)
    np.testing.assert_allclose(dp, 0.0, atol=1e-12)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("q", [(1.0, 0.3, 0.0), (2.0, -1.0, 0.5), (0.0, 0.0, 0.1)])
def test_sanity_equal_states_give_no_fluctuation(solver, q):
    dm, dp, _ = _fl(solver, q, q)
    assert np.all(dm == 0) and np.all(dp == 0)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("ql,qr", [((1.0, 0.0, 0.0), (0.7, 0.0, 0.3)),     # wet on both sides
                                   ((0.3, 0.0, 0.0), (0.0, 0.0, 0.5)),     # against a dry step
                                   ((0.0, 0.0, 0.5), (0.3, 0.0, 0.0))])    # the same, mirrored
def test_lake_at_rest_over_a_bed_step_gives_no_fluctuation(solver, ql, qr):
    """Still water: the step's thrust balances the pressure, wet or with the step emerging."""
    dm, dp, _ = _fl(solver, ql, qr)
    np.testing.assert_allclose(dm, 0.0, atol=1e-15)
    np.testing.assert_allclose(dp, 0.0, atol=1e-15)


@pytest.mark.parametrize("solver", SOLVERS)
def test_supersonic_flow_is_upwinded(solver):
    """Flow faster than its waves: everything goes to the downstream cell (not for Rusanov)."""
    ql, qr = (1.0, 8.0, 0.0), (1.05, 8.1, 0.0)
    dm, dp, _ = _fl(solver, ql, qr)
    if solver == "rusanov":
        assert np.abs(dm).max() > 0  # Rusanov is central: it always diffuses both ways
    else:
        np.testing.assert_allclose(dm, 0.0, atol=1e-3 * np.abs(dp).max())


def _godunov_flux(ql, qr):
    """The exact Riemann solution's flux at x/t = 0 (flat bed)."""
    from continuum.verification.exact import ExactRiemann

    g = P[0]
    h, u = ExactRiemann(ql[0], ql[1] / ql[0], qr[0], qr[1] / qr[0], g=g).sample(np.array([0.0]), 1.0)
    return np.array([h[0] * u[0], h[0] * u[0] ** 2 + 0.5 * g * h[0] ** 2])


@pytest.mark.parametrize("solver,expected_order", [("rusanov", 0.9), ("osher", 1.8), ("hllem", 1.8)])
@pytest.mark.parametrize("left,right", [((1.0, 0.5), (0.8, 0.9)), ((1.0, 0.0), (0.5, 0.0)),
                                        ((1.0, 2.0), (1.0, -2.0))], ids=["mixed", "dam", "two shocks"])
def test_numerical_flux_approaches_the_godunov_flux(solver, expected_order, left, right):
    """F(ql) + D- against the exact Riemann solution's flux as the jump shrinks: the upwind
    solvers (Osher, HLLEM) at second order in the jump, Rusanov at first."""
    errors = []
    for eps in (0.2, 0.1, 0.05):
        h_r = left[0] + eps * (right[0] - left[0])
        u_r = left[1] + eps * (right[1] - left[1])
        ql, qr = (left[0], left[0] * left[1], 0.0), (h_r, h_r * u_r, 0.0)
        dm, _, _ = _fl(solver, ql, qr)
        f_num = np.array(mt.flux(SW, ql, P))[:2] + dm[:2]
        errors.append(np.abs(f_num - _godunov_flux(ql, qr)).max())
    observed = np.log2(errors[1] / errors[2])
    assert observed >= expected_order, f"errors {errors}, observed order {observed:.2f}"


@pytest.mark.parametrize("solver", SOLVERS)
def test_dry_interface_is_finite(solver):
    dm, dp, s = _fl(solver, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert np.all(np.isfinite(dm)) and np.all(np.isfinite(dp))
    assert s == pytest.approx(2 * np.sqrt(9.81), rel=1e-12)
