"""Wall-layer fits and wall values on cross-width profiles of known shape (bin averages in closed form)."""
import math

import numpy as np
import pytest

from dem.analysis.wall_layer import NO_PLATEAU, PLATEAU, fit_wall_layer, layer_model, wall_value

D = 1.0e-3


def _edges(width_d, bin_d=1.0):
    return np.arange(int(round(width_d / bin_d)) + 1) * bin_d * D


def _parabola_bins(edges, width, depth=0.6):
    # bin averages of 1 - depth (2x/W - 1)^2, exactly
    F = lambda x: x - depth * (width / 6) * (2 * x / width - 1) ** 3  # noqa: E731  antiderivative
    return (F(edges[1:]) - F(edges[:-1])) / np.diff(edges)


@pytest.mark.parametrize("width_d", [10, 20, 40, 60, 133])
def test_parabola_has_no_plateau_at_any_width(width_d):
    edges = _edges(width_d)
    width = edges[-1]
    y = _parabola_bins(edges, width)
    rng = np.random.default_rng(width_d)
    se = np.full(y.size, 0.005)
    fit = fit_wall_layer(edges, y + se * rng.standard_normal(y.size), se, width, D)
    assert fit["verdict"] == NO_PLATEAU, fit


def test_exponential_layer_length_within_ten_percent():
    edges = _edges(60)
    width = edges[-1]
    y = layer_model(edges, 0.3, 0.5, 5 * D, width)
    se = np.full(y.size, 0.003 * 0.3)
    y = y + se * np.random.default_rng(1).standard_normal(y.size)
    fit = fit_wall_layer(edges, y, se, width, D)
    assert fit["l"] == pytest.approx(5 * D, rel=0.10)
    assert fit["verdict"] == PLATEAU
    # L = l ln(a / 0.05) = 5 d ln 10
    assert fit["L"] == pytest.approx(5 * D * math.log(10), rel=0.10)
    assert fit["p_value"] > 1e-3 and fit["r2"] > 0.99


def test_length_interval_covers_the_truth():
    # Coverage of the 95 % Student-t interval of l over noisy replicates.
    edges = _edges(40)
    width = edges[-1]
    truth = layer_model(edges, 1.0, 0.4, 3 * D, width)
    rng = np.random.default_rng(5)
    se = np.full(truth.size, 0.01)
    hits = 0
    n = 200
    for _ in range(n):
        fit = fit_wall_layer(edges, truth + se * rng.standard_normal(truth.size), se, width, D)
        lo, hi = fit["l_interval_95"]
        hits += lo <= 3 * D <= hi
    assert 0.90 <= hits / n <= 0.99


@pytest.mark.parametrize("shape", ["exponential", "parabola"])
def test_wall_value_does_not_depend_on_the_bin_width(shape):
    width = 20 * D
    values = []
    for bin_d in (0.5, 1.0, 2.0):
        edges = _edges(20, bin_d)
        y = layer_model(edges, 1.0, 0.4, 5 * D, width) if shape == "exponential" else _parabola_bins(edges, width)
        values.append(wall_value(edges, y, D))
    # the true average over [0, d]
    if shape == "exponential":
        exact = 1 - 0.4 * 5 * (1 - math.exp(-0.2)) - 0.4 * 5 * (math.exp(-3.8) - math.exp(-4.0))
    else:
        exact = _parabola_bins(np.array([0.0, D]), width)[0]
    assert values == pytest.approx([exact] * 3, rel=2e-3)
