"""The shape-factor law's fit (workflows/alpha_law.py) on synthetic runs drawn from a known law."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import least_squares

from continuum.models.closures import Closure
from workflows.alpha_law import fit_alpha_law, fit_alpha_law_runs

C_STAR = 0.60
TRUE = (0.66, 0.08)                         # alpha_flow, dilation_scale
C = np.linspace(0.34, 0.595, 8)             # dilation 0.008 to 0.43: across the transition


def truth(c, a_f=TRUE[0], delta=TRUE[1]):
    return a_f + (1 - a_f) * np.exp(-(1 - c / C_STAR) / delta)


def test_noise_free_runs_give_the_law_back_and_a_closure_table():
    fit = fit_alpha_law(truth(C), C, C_STAR, np.full(C.size, 0.01))
    assert fit["converged"] and fit["dof"] == 6
    assert fit["alpha_law"]["alpha_flow"] == pytest.approx(TRUE[0], abs=1e-8)
    assert fit["alpha_law"]["dilation_scale"] == pytest.approx(TRUE[1], abs=1e-8)
    closure = Closure.from_mapping({"format": "granflow.closure/1", **Closure().to_json_dict(),
                                    "alpha_law": fit["alpha_law"]})
    np.testing.assert_allclose(closure.alpha_law.alpha(C, C_STAR), truth(C), rtol=1e-8)
    json.dumps(fit, allow_nan=False)                           # JSON-ready


def test_covariance_matches_an_independent_gauss_newton_estimate():
    rng = np.random.default_rng(7)
    sigma = np.full(C.size, 0.02)
    a = truth(C) + rng.normal(0, sigma)
    fit = fit_alpha_law(a, C, C_STAR, sigma)
    # scipy least_squares on the whitened residuals, with a numerical Jacobian at its optimum
    res = least_squares(lambda p: (truth(C, *p) - a) / sigma, x0=[0.7, 0.1], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    s2 = float(np.sum(res.fun ** 2)) / (C.size - 2)
    cov = np.linalg.inv(res.jac.T @ res.jac) * s2
    got = [fit["parameters"][k]["value"] for k in ("alpha_flow", "dilation_scale")]
    np.testing.assert_allclose(got, res.x, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(fit["covariance"]), cov, rtol=1e-3)
    assert fit["reduced_chi2"] == pytest.approx(s2, rel=1e-6)


@pytest.mark.parametrize("c_noise", [0.0, 0.003])
def test_intervals_cover_the_truth_over_100_seeds(c_noise):
    """Coverage of the reported 95 % Student-t intervals, each parameter, with noise in alpha_cu
    (and in C, through the effective variance)."""
    sigma = np.full(C.size, 0.02)
    hits = {"alpha_flow": 0, "dilation_scale": 0}
    for seed in range(100):
        rng = np.random.default_rng(seed)
        c_meas = C + rng.normal(0, c_noise, C.size) if c_noise else C
        a = truth(C) + rng.normal(0, sigma)
        fit = fit_alpha_law(a, np.minimum(c_meas, C_STAR), C_STAR, sigma,
                            np.full(C.size, c_noise) if c_noise else None)
        assert fit["converged"], fit.get("reason")
        for k, true in zip(hits, TRUE):
            lo, hi = fit["parameters"][k]["interval"]
            hits[k] += lo <= true <= hi
    for k, n in hits.items():
        assert 88 <= n <= 99, (k, n)


def test_quality_gate_refuses_with_reasons():
    few = fit_alpha_law(truth(C[:3]), C[:3], C_STAR, np.full(3, 0.01))
    assert not few["converged"] and "dof >= 2" in few["reason"]
    same = np.repeat(C[[0, 5]], 3)
    two = fit_alpha_law(truth(same), same, C_STAR, np.full(6, 0.01))
    assert not two["converged"] and "2 distinct concentrations" in two["reason"]
    over = fit_alpha_law(truth(C), C + 0.01, C_STAR, np.full(C.size, 0.01))
    assert not over["converged"] and "exceeds C*" in over["reason"]


def test_a_compact_only_campaign_flags_the_flowing_value_as_extrapolated():
    c = np.linspace(0.57, 0.598, 6)           # dilation below 0.05: less than twice the scale
    fit = fit_alpha_law(truth(c), c, C_STAR, np.full(c.size, 0.002))
    if fit["converged"]:
        assert not fit["sampled"]["beyond_two_scales"] and "extrapolation" in fit["note"]
    else:
        assert "not determined" in fit["reason"]


def test_reads_the_results_table_columns_and_tests_the_constant():
    rng = np.random.default_rng(11)
    sigma = np.full(C.size, 0.01)
    runs = pd.DataFrame({"alpha_cu": truth(C) + rng.normal(0, sigma), "alpha_cu_stderr": sigma,
                         "C": C, "C_stderr": np.full(C.size, 1e-3), "Fr": np.linspace(0.1, 2.0, C.size)})
    fit = fit_alpha_law_runs(runs, C_STAR)
    assert fit["converged"] and fit["data"]["Fr"][-1] == 2.0
    assert fit["constant"]["p_value"] < 1e-3                   # the law, not a constant, explains these runs
    flat = runs.assign(alpha_cu=0.7 + rng.normal(0, sigma))
    const = fit_alpha_law_runs(flat, C_STAR)
    # a constant alpha_cu: the F-test finds no rise towards C* (or the scale is not determined)
    assert const["constant"]["p_value"] > 0.01 or not const["converged"]
    assert const["constant"]["alpha_cu"] == pytest.approx(0.7, abs=0.01)
