"""Riemann solvers: consistency and agreement, parametrized over the registry."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from continuum.models import model_table as mt
from continuum.core.riemann import SOLVERS, fluctuations, path_jump

P = np.array([9.81, 1e-10])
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
def test_bed_step_conserves_mass_and_the_momentum_jump_is_the_hydrostatic_thrust(solver, ql, qr):
    """Across a bed step the mass fluctuations add up to the flux jump (one mass flux per face),
    and the momentum ones to the flux jump plus the pressure the step takes,
    g/2 (h^2 - h*^2) on each side, h* the depth on the higher bed (Audusse et al. 2004)."""
    ql = (ql[0], ql[0] * ql[1], ql[2])
    qr = (qr[0], qr[0] * qr[1], qr[2])
    dm, dp, _ = _fl(solver, ql, qr)
    b_star = max(ql[2], qr[2])
    hl_star = max(0.0, ql[0] + ql[2] - b_star)
    hr_star = max(0.0, qr[0] + qr[2] - b_star)
    g = P[0]
    flux_jump_mass = qr[1] - ql[1]
    flux_jump_momentum = (qr[1] ** 2 / qr[0] + 0.5 * g * qr[0] ** 2) - (ql[1] ** 2 / ql[0] + 0.5 * g * ql[0] ** 2)
    thrust = 0.5 * g * (ql[0] ** 2 - hl_star ** 2) - 0.5 * g * (qr[0] ** 2 - hr_star ** 2)
    scale = 1.0 + abs(flux_jump_momentum) + abs(thrust)
    assert dm[0] + dp[0] == pytest.approx(flux_jump_mass, rel=1e-10, abs=1e-10)
    assert dm[1] + dp[1] == pytest.approx(flux_jump_momentum + thrust, rel=1e-10, abs=1e-10 * scale)
    assert dm[2] == 0.0 and dp[2] == 0.0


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


def test_solvers_agree_on_a_weak_jump():
    """For a weak jump the HLLEM and Osher fluctuations agree to first order in the jump."""
    ql, qr = (1.0, 0.2, 0.0), (1.001, 0.2005, 0.0)
    dm_o, dp_o, _ = _fl("osher", ql, qr)
    dm_h, dp_h, _ = _fl("hllem", ql, qr)
    scale = np.abs(_adq(ql, qr)).max()
    assert np.abs(dm_o - dm_h).max() < 0.5 * scale
    assert np.abs(dp_o - dp_h).max() < 0.5 * scale


@pytest.mark.parametrize("solver", SOLVERS)
def test_dry_interface_is_finite(solver):
    dm, dp, s = _fl(solver, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert np.all(np.isfinite(dm)) and np.all(np.isfinite(dp))
    assert s == pytest.approx(2 * np.sqrt(9.81), rel=1e-12)
