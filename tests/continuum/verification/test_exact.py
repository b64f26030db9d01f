"""The exact shallow-water Riemann solver checked against the jump conditions it must satisfy."""
import math

import numpy as np
import pytest

from continuum.verification.exact import ExactRiemann

G = 9.81


def _rh_residual(h1, u1, h2, u2):
    """Rankine-Hugoniot: the shock speed from mass and from momentum must agree."""
    s_mass = (h2 * u2 - h1 * u1) / (h2 - h1)
    s_mom = (h2 * u2**2 + 0.5 * G * h2**2 - h1 * u1**2 - 0.5 * G * h1**2) / (h2 * u2 - h1 * u1)
    return abs(s_mass - s_mom) / max(abs(s_mass), 1.0)


def test_dam_break_star_state_satisfies_rankine_hugoniot_and_invariant():
    e = ExactRiemann(1.0, 0.0, 0.1, 0.0, g=G)
    hs, us = e.star()
    assert _rh_residual(0.1, 0.0, hs, us) < 1e-12
    # across the left rarefaction u + 2c is constant
    assert us + 2 * math.sqrt(G * hs) == pytest.approx(2 * math.sqrt(G), rel=1e-12)


def test_two_shocks_both_satisfy_rankine_hugoniot():
    e = ExactRiemann(1.0, 2.0, 1.0, -2.0, g=G)
    hs, us = e.star()
    assert hs > 1.0 and abs(us) < 1e-12
    assert _rh_residual(1.0, 2.0, hs, us) < 1e-12
    assert _rh_residual(1.0, -2.0, hs, us) < 1e-12


def test_two_rarefactions_keep_riemann_invariants():
    e = ExactRiemann(1.0, -1.0, 1.0, 1.0, g=G)
    hs, us = e.star()
    c, cs = math.sqrt(G), math.sqrt(G * hs)
    assert -1.0 + 2 * c == pytest.approx(us + 2 * cs, rel=1e-12)
    assert 1.0 - 2 * c == pytest.approx(us - 2 * cs, rel=1e-12)


@pytest.mark.parametrize("h_l,h_r", [(1.0, 0.0), (0.0, 1.0)])
def test_dry_bed_front_moves_at_two_celerities(h_l, h_r):
    e = ExactRiemann(h_l, 0.0, h_r, 0.0, g=G)
    front = 2 * math.sqrt(G) * (1 if h_r == 0 else -1)
    x = np.array([front * 0.999, front * 1.001])
    h, _ = e.sample(x, 1.0)
    # just inside the front the bed is wet, just beyond it dry
    assert h[0] > 0 and h[1] == 0


def test_dry_middle_has_a_dry_region():
    e = ExactRiemann(1.0, -7.0, 1.0, 7.0, g=G)
    assert e.dry_middle
    h, u = e.sample(np.array([-0.5, 0.0, 0.5]), 1.0)
    assert np.all(h == 0)
    with pytest.raises(ValueError):
        e.star()


def test_mass_is_conserved_by_the_exact_solution():
    e = ExactRiemann(1.0, 0.0, 0.1, 0.0, g=G)
    edges = np.linspace(-5, 5, 2001)
    h, _ = e.cell_averages(edges, 0.5)
    assert h.sum() * 0.005 == pytest.approx(5 * 1.0 + 5 * 0.1, rel=2e-3)
