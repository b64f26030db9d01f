"""The force balance of dem.simulation.force_balance on forces known by construction."""
from __future__ import annotations

import numpy as np
import pytest

from dem.simulation.force_balance import balance


def _series(weight, base_y, n=40, dt=0.01, mass=1.0):
    """Frames of a layer of ``mass`` whose only downslope forces are its weight and a constant base
    shear: its momentum grows at their sum (Newton)."""
    t = np.arange(n) * dt
    base = np.tile([0.0, base_y, 0.0], (n, 1))
    zeros = np.zeros((n, 3))
    momentum = (weight[1] + base_y) * t
    return t, np.asarray(weight, float), base, zeros, zeros, np.ones(n), momentum


def test_a_decelerating_layer_on_a_level_channel_has_its_residual_as_a_share_of_the_normal_weight():
    # no downslope weight: the base's shear is all there is, -0.4 of the 10 N normal weight
    out = balance(*_series([0.0, 0.0, -10.0], -4.0))
    assert out["residual_of"] == "weight_normal"
    assert out["residual"]["value"] == pytest.approx(-0.4)
    assert out["residual_from_momentum"] == pytest.approx(-0.4)
    assert np.isfinite(out["residual"]["stderr"])


def test_a_steady_layer_on_a_slope_balances_its_downslope_weight():
    out = balance(*_series([0.0, 3.0, -9.0], -3.0))
    assert out["residual_of"] == "weight_downslope"
    assert out["residual"]["value"] == pytest.approx(0.0, abs=1e-12)
    assert out["residual_from_momentum"] == pytest.approx(0.0, abs=1e-12)
    assert out["balanced"] is True
