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
def test_fluctuations_sum_to_the_path_jump(solver, ql, qr):
    ql = (ql[0], ql[0] * ql[1], ql[2])
    qr = (qr[0], qr[0] * qr[1], qr[2])
    dm, dp, s = _fl(solver, ql, qr)
    np.testing.assert_allclose(dm + dp, _adq(ql, qr), rtol=1e-10, atol=1e-10)
    assert np.isfinite(s) and s >= 0


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("q", [(1.0, 0.3, 0.0), (2.0, -1.0, 0.5), (0.0, 0.0, 0.1)])
def test_equal_states_give_no_fluctuation(solver, q):
    dm, dp, _ = _fl(solver, q, q)
    assert np.all(dm == 0) and np.all(dp == 0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_lake_at_rest_over_a_bed_step_gives_no_fluctuation(solver):
    dm, dp, _ = _fl(solver, (1.0, 0.0, 0.0), (0.7, 0.0, 0.3))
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
