"""Kinetic-theory functions and the f0 / mu(I) fits."""
from __future__ import annotations

import math

import numpy as np
import pytest

from dem.analysis.rheology import RheologyError, f0_model, f1, f2, f4, f5, fit_f0, fit_mu_I, g0, mu_model


def test_dilute_limits():
    # c -> 0, elastic: ideal gas pressure, the Chapman-Enskog viscosity and conductivity of hard spheres
    c = 1e-9
    assert f1(c, 1.0) / c == pytest.approx(1.0, rel=1e-6)
    assert f2(c, 1.0) == pytest.approx(5 * math.sqrt(math.pi) / 96, rel=1e-6)
    assert f4(c, 1.0) == pytest.approx(25 * math.sqrt(math.pi) / 128, rel=1e-6)
    assert f5(0.3, 1.0) == 0.0
    assert g0(0.0) == 1.0 and np.isinf(g0(0.64))


def test_dense_values_grow_and_match_direct_formula():
    c, e, cs = 0.5, 0.87, 0.64
    eta = (1 + e) / 2
    g = (1 - c / cs) ** (-2.5 * cs)
    assert f1(c, e) == pytest.approx(c * (1 + 4 * c * eta * g))
    assert f5(c, e) == pytest.approx(12 / math.sqrt(math.pi) * c * c * g * (1 - e * e))
    cs_ = np.linspace(0.05, 0.6, 12)
    assert np.all(np.diff(f2(cs_, e)) > 0) and np.all(np.diff(f1(cs_, e)) > 0)
    with pytest.raises(RheologyError, match="restitution"):
        f1(0.3, 1.5)


def test_fit_f0_recovers_parameters():
    rng = np.random.default_rng(0)
    c = np.linspace(0.3, 0.6, 25)
    m, gamma, cs = 2.5, 0.004, 0.64
    y = f0_model(c, m, gamma, cs)
    sig = 0.01 * np.ones_like(y)
    res = fit_f0(c, y + sig * rng.standard_normal(c.size), sig, c_star=cs)
    assert res["converged"]
    pm = res["parameters"]
    assert abs(pm["m"]["value"] - m) < 4 * pm["m"]["stderr"] + 0.05
    assert abs(pm["gamma"]["value"] - gamma) < 4 * pm["gamma"]["stderr"] + 1e-4
    assert len(res["residuals"]) == 25 and res["rms_residual"] < 0.03
    assert f0_model(0.64, m, gamma, cs) == 0.0 and f0_model(0.0, m, 1e-9, cs) == pytest.approx(1.0)


def test_fit_reports_non_convergence():
    res = fit_f0([0.4, 0.5], [0.1, 0.2])
    assert not res["converged"] and "too few points" in res["reason"]
    res = fit_f0(np.linspace(0.3, 0.6, 10), np.full(10, 5.0))  # f0 cannot exceed 1
    assert not res["converged"] and "reason" in res and "parameters" not in res
    assert "outside the model's range (0, 1) at 10 of 10 points" in res["reason"]
    assert res["points_out_of_range"] == 10


def test_fit_mu_I():
    I = np.logspace(-2.5, 0, 30)
    mu = mu_model(I, 0.38, 0.64, 0.28)
    res = fit_mu_I(I, mu * (1 + 0.001 * np.sin(7 * I)))
    assert res["converged"]
    assert res["parameters"]["mu_s"]["value"] == pytest.approx(0.38, abs=0.01)
    assert res["parameters"]["I_0"]["value"] == pytest.approx(0.28, rel=0.1)
